"""An XDMF 2 sidecar for ``particles.h5`` so ParaView (and VisIt) open the H5MD data in place.

Neither ParaView nor OVITO reads H5MD itself; XDMF is a small XML file that
points into the HDF5 datasets (no copy): one grid per frame in a temporal
collection, each a cloud of vertices with ``velocity``, ``radius`` and
``species`` attributes (in ParaView: open ``particles.xdmf`` with the
"XDMF Reader", then a Glyph filter with a sphere scaled by ``radius``, scale
factor 2, as the glyph scale is a diameter).
"""
from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

from dem.particles import h5md
from dem.particles.frames import ParticleFrames
from granflow_io import write_text


def _slab(h5_name: str, dataset: str, t: int, n_frames: int, n: int, width: int) -> str:
    """A HyperSlab item: frame t of a (T, N, width) dataset."""
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{n} {width}" Type="HyperSlab">'
            f'<DataItem Dimensions="3 3" Format="XML">{t} 0 0 1 1 1 1 {n} {width}</DataItem>'
            f'<DataItem Dimensions="{n_frames} {n} {width}" NumberType="Float" Precision="8" Format="HDF">'
            f'{h5_name}:/{dataset}</DataItem></DataItem>')


def write_xdmf(h5_path, out=None) -> Path:
    """Write ``particles.xdmf`` beside an H5MD ``particles.h5`` (or to ``out``); returns its path."""
    frames = ParticleFrames.open(h5_path)
    if frames.source != "h5md":
        raise ValueError(f"{h5_path}: XDMF needs the H5MD layout (this file is {frames.source}); "
                         "re-write it with granflow's current writer")
    out = Path(out) if out else Path(h5_path).with_suffix(".xdmf")
    n, nt = frames.n_particles, frames.n_frames
    name = quoteattr(str(Path(h5_path).resolve()) if out.parent.resolve() != Path(h5_path).resolve().parent
                     else Path(h5_path).name)[1:-1]
    g = h5md.GROUP
    fixed = (f'<Attribute Name="radius" AttributeType="Scalar" Center="Node"><DataItem Dimensions="{n}" '
             f'NumberType="Float" Precision="8" Format="HDF">{name}:/{g}/radius</DataItem></Attribute>'
             f'<Attribute Name="species" AttributeType="Scalar" Center="Node"><DataItem Dimensions="{n}" '
             f'NumberType="Int" Precision="4" Format="HDF">{name}:/{g}/species</DataItem></Attribute>')
    lines = ['<?xml version="1.0" ?>', '<Xdmf Version="2.0">', "<Domain>",
             '<Grid Name="grains" GridType="Collection" CollectionType="Temporal">']
    for t in range(nt):
        lines.append(
            f'<Grid Name="frame {t}" GridType="Uniform"><Time Value="{float(frames.times[t])!r}"/>'
            f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>'
            f'<Geometry GeometryType="XYZ">{_slab(name, g + "/position/value", t, nt, n, 3)}</Geometry>'
            f'<Attribute Name="velocity" AttributeType="Vector" Center="Node">'
            f'{_slab(name, g + "/velocity/value", t, nt, n, 3)}</Attribute>{fixed}</Grid>')
    lines += ["</Grid>", "</Domain>", "</Xdmf>"]
    return write_text(out, "\n".join(lines) + "\n")
