# @package _global_
# The paper preset keeps conf/algo/sarl_fast.yaml as it stands.
{}
