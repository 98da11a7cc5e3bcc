"""``av4ev preflight``'s core: the go/no-go checks before the kart moves (no CLI here)."""

from av4ev_cli.preflight.checks import Check
from av4ev_cli.preflight.run import PreflightConfig, PreflightResult, run_preflight

__all__ = ["Check", "PreflightConfig", "PreflightResult", "run_preflight"]
