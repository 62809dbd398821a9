# @package _global_
# Small preset: each stage finishes in a few minutes on 2 CPU cores (README's main command, tests).
preset_name: quick
