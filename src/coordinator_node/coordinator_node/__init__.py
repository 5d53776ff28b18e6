"""HetGNN coordinator, baselines, the episode loop and the /rearrange service."""
