# Reference bags of the paper's scenarios: bags/<name>/, made by `eha bags` from the runs of
# config/scenarios.yaml with the nodes as processes and bag_recorder. A bag of one run has the
# contract's topic names; a bag of several runs has them under /<run> (/linear/eha/...).
step_load: {scenario: step_load, runs: [nonlinear]}
refeeding: {scenario: refeeding, runs: [with_refeeding, linear]}
low_velocity_fixed: {scenario: friction_compensation, runs: [fixed]}
low_velocity_gain_variable: {scenario: friction_compensation, runs: [gain_variable]}
internal_leakage: {scenario: internal_leakage, runs: [healthy, leaking]}
