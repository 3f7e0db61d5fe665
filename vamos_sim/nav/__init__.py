"""Closed-loop navigation in simulation: the paper's experiments, with and without modulation.

Public API::

    get_scenario(name, seed), scenarios(), SCENARIOS, COURSES, Scenario, Route   scenes
    check_scenario(sc, where)                                                    their checks
    load_scenario(name_or_file, seed), read_scenario(path),                      scenario files
    write_scenario(sc, path), proposer_for(sc, proposer)                         (JSON + .npy)
    ScriptedProposer, ScriptedProposerConfig, PaliGemmaProposer, Proposer,       the planner's
    PlannerView, Proposal                                                        part
    StateMachine, StateMachineConfig, Action                                     the paper's loop
    EpisodeBatch, EpisodeConfig, EpisodeResult                                   the episode (one
                                                                                 implementation,
                                                                                 batched)
    run_batch, RunConfig, RunResult                                              bench's runs
    summarise, by_mode                                                           the metrics
    SensingConfig, elevation_map, camera_rig                                     what is sensed
    vamos_sim.nav.bench                                                          ``vamos-sim bench``
    vamos_sim.nav.envs                                                           gymnasium envs
                                                                                 (registered on
                                                                                 its import)
"""

from vamos_sim.nav.episode import EpisodeBatch, EpisodeResult
from vamos_sim.nav.metrics import by_mode, summarise
from vamos_sim.nav.proposer import (
    PaliGemmaProposer,
    PlannerView,
    Proposal,
    Proposer,
    ScriptedProposer,
    ScriptedProposerConfig,
)
from vamos_sim.nav.rules import EpisodeConfig
from vamos_sim.nav.runner import RunConfig, RunResult, run_batch
from vamos_sim.nav.scenario_file import load_scenario, proposer_for, read_scenario, write_scenario
from vamos_sim.nav.scenarios import (
    COURSES,
    SCENARIOS,
    Route,
    Scenario,
    check_scenario,
    get_scenario,
    scenarios,
)
from vamos_sim.nav.sensing import SensingConfig, camera_rig, elevation_map
from vamos_sim.nav.statemachine import Action, StateMachine, StateMachineConfig

__all__ = [
    "COURSES",
    "SCENARIOS",
    "Action",
    "EpisodeBatch",
    "EpisodeConfig",
    "EpisodeResult",
    "PaliGemmaProposer",
    "PlannerView",
    "Proposal",
    "Proposer",
    "Route",
    "RunConfig",
    "RunResult",
    "Scenario",
    "ScriptedProposer",
    "ScriptedProposerConfig",
    "SensingConfig",
    "StateMachine",
    "StateMachineConfig",
    "by_mode",
    "camera_rig",
    "check_scenario",
    "elevation_map",
    "get_scenario",
    "load_scenario",
    "proposer_for",
    "read_scenario",
    "run_batch",
    "scenarios",
    "summarise",
    "write_scenario",
]
