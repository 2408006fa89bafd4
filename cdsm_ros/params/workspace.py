"""The ``workspace.*`` parameters: sampling, volume estimate and cable length source.

:func:`cdsm_ros.workspace_box.prepare` takes its defaults and its ranges from here.
"""

from __future__ import annotations

from cdsm_ros.params.spec import Param, PER_CABLE, Spec

#: Most ``workspace.samples``. Measured on the project's machine (2 cores, 24 GB; other jobs
#: running), default robot, one computation as the worker process runs it (one BLAS thread,
#: nice 10; time of the computation, peak RSS of the process; the worker's start adds
#: ~0.5 s): 200 k: 0.4 s, 0.12 GB; 1 M: 2.0 s, 0.22 GB; 2 M: 4.3 s, 0.35 GB; 5 M: 11.5 s,
#: 0.71 GB; 10 M: 25.6 s, 1.34 GB (about 2.5 s and 0.13 GB per million samples). 5 M keeps
#: a request under about 15 s and the worker under 1 GB, and more samples buy almost
#: nothing: from 2 M to 5 M the hull volume grows by 0.04 % (5 M to 10 M: 0.02 %), the reach
#: and the ellipsoid not at all (the boundary grid holds the extremes); only the voxel
#: estimate keeps growing with the density (0.9 %, then 0.5 %).
SAMPLES_MAX = 5_000_000

#: The ``workspace.*`` parameters (workspace_node and ``cdsm workspace``).
WORKSPACE = Spec('workspace', 'workspace.', [
    Param('workspace.samples', 'int', 200_000,
          f'uniform random samples of the actuator box, at most {SAMPLES_MAX} (5 M: about '
          '13 s and 0.7 GB in the worker process)', minimum=1, maximum=SAMPLES_MAX),
    Param('workspace.seed', 'int', 0, 'seed of the sampling RNG (numpy PCG64)',
          minimum=0, maximum=2 ** 63 - 1),
    Param('workspace.voxel_size', 'float', 0.002,
          'voxel edge of the occupancy volume estimate', 'm', 1e-5, 1.0),
    Param('workspace.boundary_grid', 'int', 9,
          'grid points per edge on each face of the actuator box: 0 (none) or 2..64',
          minimum=0, maximum=64),
    Param('workspace.length_source', 'str', 'motor_limits',
          'motor_limits: cable ranges from actuation.angle_min/max through the spool '
          'mapping; cable_ranges: workspace.cable_length_min/max'),
    Param('workspace.cable_length_min', 'float[]', (0.065, 0.065, 0.065),
          'lower cable length per cable for cable_ranges, > 0', 'm', length=PER_CABLE),
    Param('workspace.cable_length_max', 'float[]', (0.105, 0.105, 0.105),
          'upper cable length per cable for cable_ranges, >= cable_length_min', 'm',
          length=PER_CABLE),
    Param('workspace.cloud_max_points', 'int', 50_000,
          'most tip points published on workspace/points', minimum=1, maximum=10_000_000),
    Param('workspace.compute_on_start', 'bool', True,
          'compute once at start-up (and publish the cloud)'),
], notes='workspace_node and `cdsm workspace` (which reads the params file) compute the same '
         'thing from them (`length_source: motor_limits`: what the actuators can really do).')
