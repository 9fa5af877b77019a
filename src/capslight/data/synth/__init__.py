"""The embedded default dataset: piecewise-planar scenes textured with scikit-image's bundled photographs.

* :mod:`~capslight.data.synth.textures`: the photographs of each split and the procedural texture bank;
* :mod:`~capslight.data.synth.scene`: scenes (a room corner with boxes, every plane textured) and cameras in them;
* :mod:`~capslight.data.synth.render`: the ray-caster (exact images and depth) and the per-view photometric chain;
* :mod:`~capslight.data.synth.build`: views to pairs to shards, the resumable locked build with its manifest, the
  generator levers (:class:`SynthOptions`) and ``capslight-data synth``.
"""

from capslight.data.synth.build import (
    GENERATOR_VERSION,
    LOCK_FILE,
    SynthOptions,
    build_synth_dataset,
    build_synth_shard,
    pair_overlap,
    synth_main,
)
from capslight.data.synth.render import apply_photometric, render_view
from capslight.data.synth.scene import Plane, Scene, roll_and_zoom, sample_camera, sample_scene
from capslight.data.synth.textures import (
    PROCEDURAL_BANK_SIZE,
    SPLIT_PHOTOS,
    TEXTURE_MODES,
    load_photo,
    load_texture,
    procedural_names,
    procedural_texture,
)

__all__ = [
    "SPLIT_PHOTOS",
    "TEXTURE_MODES",
    "PROCEDURAL_BANK_SIZE",
    "GENERATOR_VERSION",
    "LOCK_FILE",
    "SynthOptions",
    "procedural_names",
    "procedural_texture",
    "load_texture",
    "load_photo",
    "Plane",
    "Scene",
    "sample_scene",
    "sample_camera",
    "roll_and_zoom",
    "render_view",
    "apply_photometric",
    "pair_overlap",
    "build_synth_shard",
    "build_synth_dataset",
    "synth_main",
]
