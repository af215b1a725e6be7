"""A café deployment simulator: episodes of a robot probing people, with ROS 2 bags,
ground-truth keypoints and two annotators' labels in the shape of the paper's dataset.

    from readtheroom.sim import simulate
    ds = simulate("data/sim", keypoints_only=True)   # -> readtheroom.formats.Dataset

See docs/simulator.md for the model and its parameters.
"""

from readtheroom.sim.dataset import simulate
from readtheroom.sim.episode import SimulatedEpisode, simulate_episode
from readtheroom.sim.scenario import EpisodePlan, PersonPlan, SimConfig, plan_dataset

__all__ = [
    "EpisodePlan",
    "PersonPlan",
    "SimConfig",
    "SimulatedEpisode",
    "plan_dataset",
    "simulate",
    "simulate_episode",
]
