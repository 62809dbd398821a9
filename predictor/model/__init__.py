"""The stage 2 network and its two recipes: what it computes, how it rolls out, what its loss is."""
