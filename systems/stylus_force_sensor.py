"""The stylus force sensor: the load cell's reading from the simulated weld reaction force.

The load cell sits between the flange and the stylus; the weld ``load_cell_to_stylus`` carries
every force on the stylus. Its reaction (docs/design.md §5) gives the contact force on the stylus:
``f_contact = -F_CJc_Jc - m_stylus * g`` (expressed in the stylus frame, whose z is the stylus
axis). The cell reads the compressive component, ``-f_contact . z`` (N, positive when the ball
is pushed back towards the flange), plus the cell's imperfections: a constant bias (removed by
taring), white noise, quantisation and saturation at its capacity. The reading is sampled and
held at the cell's rate, as a real transmitter's. (No ``from __future__ import annotations``:
the scenario loads :class:`LoadCellConfig` with ``yaml_load_typed``, which reads field types.)
"""

import functools
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import LeafSystem, ValueProducer


@dataclass
class LoadCellConfig:
    """The 1 kg single-axis load cell behind the stylus.

    ``noise_std`` and ``resolution`` are assumptions for a 24-bit transmitter at
    ``rate_hz``; ``bias`` is the untared offset (the probe controller tares it away);
    readings saturate at +-``capacity``. ``noise_enabled: false`` gives the ideal force (no bias,
    noise or quantisation; still saturated).
    """

    capacity: float = 9.81
    noise_std: float = 0.003
    bias: float = 0.05
    resolution: float = 0.001
    rate_hz: float = 500.0
    noise_enabled: bool = True
    seed: int = 0


#: Standard-normal draws per generator: a new generator per sample cost 2.9 % of a probe's
#: simulation (issue 13).
NOISE_BLOCK = 4096


@functools.lru_cache(maxsize=4)
def _noise_block(seed: int, block: int) -> np.ndarray:
    """The ``block``-th NOISE_BLOCK standard-normal draws of ``seed`` (read-only)."""
    values = np.random.default_rng((seed, block)).standard_normal(NOISE_BLOCK)
    values.flags.writeable = False
    return values


def noise_sample(seed: int, sample_index: int) -> float:
    """A standard-normal draw that depends only on (seed, sample index), so readings are
    reproducible and the noise lives in the Context (the sample counter), not in an RNG object.
    Drawn a block at a time and memoised: a pure function of its arguments."""
    block, offset = divmod(int(sample_index), NOISE_BLOCK)
    return float(_noise_block(int(seed), block)[offset])


class StylusForceSensor(LeafSystem):
    """Load-cell model. Inputs ``reaction_forces`` and ``body_poses`` (the plant's own
    outputs); output ``force`` (1-vector, N). Discrete state: group 0 the reading (N, also the
    output, which Drake then copies without calling Python), group 1 the sample index."""

    def __init__(self, plant: MultibodyPlant, weld_joint_name: str, config: LoadCellConfig) -> None:
        super().__init__()
        weld = plant.GetJointByName(weld_joint_name)
        self._joint_index = int(weld.index())
        stylus = weld.child_body()
        self._stylus_index = int(stylus.index())
        self._stylus_mass = stylus.default_mass()
        self._g_W = plant.gravity_field().gravity_vector()
        self._config = config
        self._reaction = self.DeclareAbstractInputPort(
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate()
        )
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        # The ideal force as a cache entry of the two inputs: Drake recomputes it only when the
        # plant's (sampled) outputs change, once per plant step, not on each 500 Hz sample (the
        # inputs' conversion to Python lists is most of a sample's cost; issue 13).
        self._ideal = self.DeclareCacheEntry(
            "ideal_force",
            ValueProducer(allocate=lambda: AbstractValue.Make(0.0), calc=self._calc_ideal),
            {
                self.input_port_ticket(self._reaction.get_index()),
                self.input_port_ticket(self._poses.get_index()),
            },
        )
        self._reading = self.DeclareDiscreteState(1)
        self._index = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / config.rate_hz, 0.0, self._sample)
        self.DeclareStateOutputPort("force", self._reading)

    def ideal_force(self, context) -> float:
        """Compressive force along the stylus axis (N) with no cell imperfections: the z
        component of -f_contact_S, i.e. F_CJc_Jc.z + m (R_WS^T g_W).z."""
        F_CJc_Jc = self._reaction.Eval(context)[self._joint_index]
        z_W = self._poses.Eval(context)[self._stylus_index].rotation().col(2)
        return float(F_CJc_Jc.translational()[2] + self._stylus_mass * (z_W @ self._g_W))

    def sampled_force(self, context) -> float:
        """:meth:`ideal_force` (N) from its cache entry: computed once per change of the
        plant's outputs."""
        return self._ideal.Eval(context)

    def _calc_ideal(self, context, value) -> None:
        value.set_value(self.ideal_force(context))

    def set_sample_count(self, context, count: int) -> None:
        """Sets how many samples the cell in ``context`` has taken (its noise is indexed by it):
        a simulation restarted at a later time continues the uninterrupted run's noise."""
        context.get_mutable_discrete_state(self._index).SetAtIndex(0, float(count))

    def _sample(self, context, discrete_state) -> None:
        cfg = self._config
        index = context.get_discrete_state(self._index).GetAtIndex(0)
        force = self.sampled_force(context)
        if cfg.noise_enabled:
            force += cfg.bias + cfg.noise_std * noise_sample(cfg.seed, index)
            if cfg.resolution > 0:
                force = cfg.resolution * round(force / cfg.resolution)
        force = min(max(force, -cfg.capacity), cfg.capacity)
        discrete_state.get_mutable_vector(self._reading).SetAtIndex(0, force)
        discrete_state.get_mutable_vector(self._index).SetAtIndex(0, index + 1.0)
