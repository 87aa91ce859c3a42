"""The population axis sharded over devices with ``jax.sharding`` (one host or several).

Every candidate of a generation is evaluated independently (paper Figure 3: synthesis, ν-gap,
simulation per θ), so the population is the natural axis to split: a 1-D :class:`Mesh` named
``"pop"`` over the devices, the population padded to a multiple of the device count (the
padding rows repeat the first candidate and are dropped afterwards), ``theta`` placed with
``NamedSharding(mesh, P("pop"))`` and the problem data left replicated. On GPU/TPU meshes each
stage of :class:`jaxmode.Problem` runs under ``shard_map`` (every device evaluates its own rows,
no communication: each device owns whole candidates). On CPU meshes (host "devices" share the
same cores, and XLA's CPU runtime hangs on the concurrent partitions, jaxlib 0.10.2) the
shards are evaluated one after another and reassembled with the same sharding. The MODE
ask/tell step stays on one device; only the ``[pop, ...]`` results come back, through host
memory. Per row the results are bit-identical to the unsharded evaluation (tested with
``XLA_FLAGS=--xla_force_host_platform_device_count=2``).

Several hosts (``jax.distributed``)
-----------------------------------
Start one process per host with the same program and settings and call, before any other JAX
call::

    import jax
    jax.distributed.initialize(coordinator_address="host0:1234", num_processes=N, process_id=i)

(on Slurm or TPU pods the arguments are read from the environment: ``initialize()``).
``jax.devices()`` then lists the devices of every host and ``design(cfg, devices=None)``
(``jaxmode design --devices 0`` = all) builds the mesh over all of them. Every process runs the
same MODE step with the same keys, so every process holds the same trial population;
:func:`shard_population` places each process's rows on its own devices, and :func:`gather`
brings the evaluated rows back to every process (``process_allgather``), so the archives stay
identical everywhere. Write checkpoints and reports from ``jax.process_index() == 0`` only.

Examples
--------
>>> import jax.numpy as jnp
>>> from jaxmode.pipeline._sharding import population_mesh, shard_population
>>> mesh = population_mesh(1)
>>> x, n = shard_population(jnp.zeros((5, 12)), mesh)
>>> x.shape, n
((5, 12), 5)
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from ._problem import evaluate_chunk

Array = jax.Array

#: Name of the mesh axis the population is split over.
AXIS = "pop"


def population_mesh(devices: int | Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D mesh (axis ``"pop"``) over ``devices``.

    Parameters
    ----------
    devices : int, sequence of jax.Device or None
        ``None`` or ``0``: every device (of every process under ``jax.distributed``); an
        integer ``n``: the first ``n`` of :func:`jax.devices`; or explicit devices.

    Returns
    -------
    jax.sharding.Mesh

    Raises
    ------
    ValueError
        If ``devices`` asks for more devices than there are, or for a negative number.
    TypeError
        If ``devices`` is neither an integer, a sequence of devices nor None.

    Examples
    --------
    >>> dict(population_mesh(1).shape)
    {'pop': 1}
    """
    avail = jax.devices()
    if devices is None:
        devs = list(avail)
    elif isinstance(devices, bool):
        raise TypeError("devices must be an int, a sequence of jax devices or None")
    elif isinstance(devices, int | np.integer):
        n = int(devices)
        if n < 0:
            raise ValueError(f"devices must be ≥ 0 (0 = all), got {n}")
        if n > len(avail):
            raise ValueError(f"devices={n} but only {len(avail)} device(s) are available")
        devs = list(avail) if n == 0 else list(avail[:n])
    elif isinstance(devices, Sequence) and all(isinstance(d, jax.Device) for d in devices):
        devs = list(devices)
        if not devs:
            raise ValueError("devices: empty sequence")
    else:
        raise TypeError("devices must be an int, a sequence of jax devices or None")
    return Mesh(np.asarray(devs), (AXIS,))


def padded_size(pop: int, n_devices: int) -> int:
    """Smallest multiple of ``n_devices`` that holds ``pop`` rows."""
    return -(-pop // n_devices) * n_devices


def shard_population(theta: Array, mesh: Mesh) -> tuple[Array, int]:
    """Pad ``theta [pop, ...]`` to a multiple of the mesh size and split its rows over it.

    Returns the sharded array and the true population ``pop`` (the rows to keep). Under
    ``jax.distributed`` every process must pass the same ``theta``.
    """
    pop = theta.shape[0]
    n_dev = mesh.devices.size
    size = padded_size(pop, n_dev)
    if size != pop:
        # repeat the first candidate: a real, evaluable row (zeros could be an infeasible θ,
        # harmless too, but the repeated row keeps every device's work representative)
        pad = jnp.broadcast_to(theta[:1], (size - pop, *theta.shape[1:]))
        theta = jnp.concatenate([theta, pad])
    sharding = NamedSharding(mesh, P(AXIS))
    if jax.process_count() == 1:
        return jax.device_put(theta, sharding), pop
    # several processes: each places the rows its own devices own (all hold the same theta)
    host = np.asarray(theta)
    arr = jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])
    return arr, pop


def gather(x: Array, n: int | None = None) -> Array:
    """The first ``n`` rows of a (possibly sharded) array, whole, on the default device.

    The rows go through host memory (they are the small ``[pop, ...]`` results): slicing the
    sharded array would be one more SPMD program (see :func:`_per_shard` on CPU meshes).
    The result is uncommitted, as an unsharded evaluation's: a program is compiled for its
    arguments' placements, and committed results made the MODE step of a multi-device design
    compile ask and tell a second time (and would make any stage fed with them compile
    again beside the one unsharded calls use).
    """
    if x.is_fully_addressable:
        host = np.asarray(x)
    else:
        from jax.experimental import multihost_utils

        host = np.asarray(multihost_utils.process_allgather(x, tiled=True))
    host = host if n is None else host[:n]
    return jnp.asarray(host)  # the default device (local device 0), uncommitted


_STAGE_CACHE: dict = {}


def _mesh_stages(problem, mesh: Mesh):
    """The problem's six stages, each under ``shard_map`` over ``mesh`` (cached).

    ``shard_map`` rather than a sharded ``jit``: the stages hold vmapped ``while_loop`` s
    (matrix-sign Newton iterations, golden-section peaks) whose batched predicate is an
    ``any`` over the population; partitioned by XLA's SPMD pass that becomes an all-reduce
    across devices at every iteration (and it deadlocked XLA's CPU runtime here, jaxlib
    0.10.2). Under ``shard_map`` each device iterates on its own rows with no communication;
    per row the results are the same, because a converged row's state is held by the
    batching rule's select while the others iterate.
    """
    key = (id(problem), mesh)
    hit = _STAGE_CACHE.get(key)
    if hit is not None and hit[0] is problem:
        return hit[1]
    fns, opts = problem._stage_functions
    row, rep = P(AXIS), P()
    # check_vma off: the kernels' loop carries start from replicated constants (zeros, eye)
    # and become per-row inside vmap; every output is per-row, which out_specs states

    def wrap(f, in_specs, options):
        # a stage's XLA options (the ν-gap's emitters) go on this outer jit: jax.jit takes
        # compiler options at the top level only
        return jax.jit(
            jax.shard_map(f, mesh=mesh, in_specs=in_specs, out_specs=row, check_vma=False),
            compiler_options=options,
        )

    # synthesis, margin, ν-gap, simulation, e_ss, merge (_problem.STAGES)
    specs = ((row, rep), (row, row), (row, rep), (row, rep), (row, rep), (row,) * 5)
    stages = tuple(wrap(f, sp, o) for f, sp, o in zip(fns, specs, opts, strict=True))
    _STAGE_CACHE[key] = (problem, stages)
    return stages


def _per_shard(problem, xs: Array):
    """CPU meshes: each device's rows evaluated in turn, reassembled with ``xs``'s sharding.

    On XLA's CPU runtime (jaxlib 0.10.2) the SPMD programs of the stages hang when the
    partitions run concurrently (seen with ``--xla_force_host_platform_device_count=2``, also
    with ``--xla_cpu_multi_thread_eigen=false``). Host "devices" share the same cores, so
    nothing is lost by taking the shards one after another, on the first device with the
    compiled single-device stages; the result is laid out exactly as the SPMD one.
    """
    shards = sorted(xs.addressable_shards, key=lambda sh: sh.index[0].start or 0)
    # each shard's rows as an uncommitted array on the default device, as an unsharded call
    # gets them: the stages compiled for the unsharded population serve the shards too
    evs = [
        jax.block_until_ready(problem.evaluate_traced(jnp.asarray(np.asarray(sh.data))))
        for sh in shards
    ]

    def assemble(*pieces):
        arrays = [jax.device_put(p, sh.device) for p, sh in zip(pieces, shards, strict=True)]
        shape = (sum(p.shape[0] for p in pieces), *pieces[0].shape[1:])
        return jax.make_array_from_single_device_arrays(shape, xs.sharding, arrays)

    return jax.tree_util.tree_map(assemble, *evs)


def evaluate_on_mesh(problem, theta: Array, mesh: Mesh):
    """Evaluate ``theta [pop, n_params]`` (any JAX array) split over ``mesh``; the result is
    gathered, ``[pop, ...]``, on the default device. No host-side checks (traced use)."""
    xs, pop = shard_population(theta, mesh)
    if mesh.devices.size > 1 and mesh.devices.flat[0].platform == "cpu":
        return jax.tree_util.tree_map(lambda a: gather(a, pop), _per_shard(problem, xs))
    # one stage at a time (concurrent SPMD programs stalled XLA's CPU runtime, _per_shard)
    ev = evaluate_chunk(_mesh_stages(problem, mesh), problem.data, xs, overlap=False)
    return jax.tree_util.tree_map(lambda a: gather(a, pop), ev)


def evaluate_sharded(problem, theta, devices: int | Sequence[jax.Device] | Mesh | None = None):
    """:meth:`jaxmode.Problem.evaluate` with the population split over ``devices``.

    Parameters
    ----------
    problem : jaxmode.Problem
    theta : array_like ``[pop, n_params]``
    devices : int, sequence of devices, Mesh or None
        As :func:`population_mesh` (None: all devices).

    Returns
    -------
    Evaluation
        Leaves ``[pop, ...]`` on the default device, equal to the unsharded evaluation.

    Raises
    ------
    ValueError
        If ``theta`` is not ``[pop, n_params]`` with ``pop ≥ 1``.

    Examples
    --------
    >>> from jaxmode import Problem, uuv
    >>> prob = Problem.from_config()
    >>> ev = evaluate_sharded(prob, uuv.paper_candidates(), devices=1)
    >>> ev.F.shape
    (5, 5)
    """
    theta = jnp.asarray(theta, jnp.float64)
    if theta.ndim != 2 or theta.shape[1] != problem.n_params or theta.shape[0] == 0:
        raise ValueError(
            f"theta must be [pop ≥ 1, {problem.n_params}], got shape {tuple(theta.shape)}"
        )
    mesh = devices if isinstance(devices, Mesh) else population_mesh(devices)
    return evaluate_on_mesh(problem, theta, mesh)  # padded to the device count, gathered


__all__ = [
    "AXIS",
    "evaluate_on_mesh",
    "evaluate_sharded",
    "gather",
    "padded_size",
    "population_mesh",
    "shard_population",
]
