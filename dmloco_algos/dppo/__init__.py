"""DPPO: online PPO finetuning of the diffusion policy (DMLoco stage 2)."""
