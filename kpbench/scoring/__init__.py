"""The leaderboard: submission schema, validation, rliable metrics, ONNX re-evaluation, outputs."""
