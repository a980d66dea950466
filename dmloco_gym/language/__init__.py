"""The instruction corpus: free-form English locomotion commands with their goal labels."""
