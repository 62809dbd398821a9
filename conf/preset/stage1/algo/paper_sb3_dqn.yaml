# @package _global_
# The paper preset keeps conf/algo/sb3_dqn.yaml as it stands.
{}
