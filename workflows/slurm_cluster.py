"""A dask-jobqueue SLURMCluster for campaign jobs (the optional extra ``granflow[cluster]``).

    from workflows.slurm_cluster import slurm_cluster
    from workflows.campaign import Campaign, run_campaign

    cluster = slurm_cluster(queue="normal", account="proj42", ranks=4, walltime="04:00:00")
    cluster.scale(jobs=8)                                   # 8 batch jobs, one dask worker each
    run_campaign(Campaign.from_toml("campaigns/slopes.toml"), "/scratch/me/slopes",
                 executor="dask", address=cluster.scheduler_address, workers=8)

Each batch job holds one dask worker with one thread, so it runs one campaign job at a time,
and reserves ``ranks`` cores for that job's LAMMPS (the campaign's ``ranks``, launched by the
job itself with the MPICH wheel's mpiexec). The campaign folder must be on a file system the
compute nodes see (workers get absolute paths).
"""
from __future__ import annotations


def slurm_cluster(*, queue: str | None = None, account: str | None = None, ranks: int = 1,
                  memory: str = "4GB", walltime: str = "02:00:00", python: str | None = None,
                  job_extra_directives: list[str] | None = None, **kwargs):
    """A ``dask_jobqueue.SLURMCluster`` sized for one campaign job per batch job (not yet scaled)."""
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:
        raise RuntimeError("the SLURM recipe needs dask-jobqueue: pip install 'granflow[cluster]'") from None
    if not isinstance(ranks, int) or ranks < 1:
        raise ValueError(f"ranks = {ranks!r} is not allowed: expected a positive integer")
    # cores=1: one worker thread (one campaign job at a time); job_cpu: the cores SLURM reserves
    return SLURMCluster(queue=queue, account=account, cores=1, processes=1, memory=memory, walltime=walltime,
                        python=python, job_cpu=ranks, job_extra_directives=list(job_extra_directives or []),
                        **kwargs)
