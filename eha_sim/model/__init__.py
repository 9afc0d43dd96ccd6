"""The paper's nonlinear EHA model, one paper section per module: the parameters and their
rules (params, rules), the BLDC motor with its current protection (motor, Sec. III-A), the
pump with its leakages (pump), the refeeding circuit and accumulator (refeeding), the
chambers and the piston (jack), the Stribeck friction (friction) and the assembled
right-hand side (assembled), compiled by numba where installed (_jit). numpy only."""


from eha_sim.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "eha_sim.model.assembled": ("N_STATES", "StateIndex", "initial_state", "rhs"),
    "eha_sim.model.params": ("EhaParams", "ParamIndex", "ParameterError", "config_dir",
                             "load_params", "pack", "read_ros_params", "read_section"),
})
