# @package _global_
# The paper preset keeps conf/algo/sarl.yaml as it stands.
{}
