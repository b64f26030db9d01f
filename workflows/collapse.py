"""A collapse campaign's measurements (campaigns/collapse.toml): each finished job's
``dem.analysis.collapse`` from its frames, with its scene's geometry."""
from __future__ import annotations

from pathlib import Path


def collapse_from_campaign(folder, progress=print) -> dict:
    """Per finished job of a campaign folder: the collapse's erosion, runout, speeds, time to rest
    and deposit. Jobs without frames are listed with the reason."""
    from dem.analysis.collapse import collapse
    from dem.particles.frames import ParticleFrames
    from workflows.results import results_table

    folder = Path(folder)
    table = results_table(folder)     # the job folders themselves: works while the campaign runs
    jobs, left_out = [], {}
    done = table[table["status"] == "done"]
    for k, (_, row) in enumerate(done.iterrows()):
        job = row["job"]
        path = folder / "jobs" / job / "run" / "particles.h5"
        if not path.exists():
            left_out[job] = "no particles.h5 (the run sampled nothing)"
            continue
        progress(f"[collapse] {k + 1}/{len(done)} job {job}: reading {path.stat().st_size / 1e6:.0f} MB of frames")
        entry = {"job": job, **{key: float(row[f"scene.channel.{key}"]) for key in
                                ("column_length", "column_bed", "fill_height", "slope", "length", "width")
                                if f"scene.channel.{key}" in row}}
        jobs.append({**entry, **collapse(ParticleFrames.open(path))})
    return {"jobs": jobs, "left_out": left_out}
