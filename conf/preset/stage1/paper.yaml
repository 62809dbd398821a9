# @package _global_
# The paper-scale run: every number of conf/algo/*.yaml as it stands (CrowdNav's schedule).
{}
