# @package _global_
# The paper's numbers (stage 1: CrowdNav/SARL schedule; stage 2: 30 epochs, RMSprop 0.003).
preset_name: paper
