# @package _global_
# The paper-scale run: every number of conf/algo/*.yaml as it stands (CrowdNav's schedule, but 15 TD minibatches
# per RL episode for its 100: conf/algo/sarl.yaml, issue 24).
{}
