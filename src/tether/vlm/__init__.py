"""VLM planning and success evaluation for autonomous play (Gemini or any OpenAI-compatible server).

The SDKs are imported only when a client is built, so ``import tether.vlm`` works without them.
"""

from tether.vlm.backends import VLMEvaluator, VLMPlanner, make_evaluator, make_planner
from tether.vlm.clients import (
    GEMINI_DEFAULT_MODEL,
    GeminiClient,
    OpenAIClient,
    RetryPolicy,
    VLMClient,
    VLMConfigError,
    VLMConnectionError,
    VLMError,
    VLMHTTPError,
    VLMReplyError,
    VLMTimeoutError,
)
from tether.vlm.parsing import parse_plan, parse_verdict
from tether.vlm.prompts import evaluator_prompt, letters, planner_prompt

__all__ = [
    "GEMINI_DEFAULT_MODEL",
    "GeminiClient",
    "OpenAIClient",
    "RetryPolicy",
    "VLMClient",
    "VLMConfigError",
    "VLMConnectionError",
    "VLMError",
    "VLMEvaluator",
    "VLMHTTPError",
    "VLMPlanner",
    "VLMReplyError",
    "VLMTimeoutError",
    "evaluator_prompt",
    "letters",
    "make_evaluator",
    "make_planner",
    "parse_plan",
    "parse_verdict",
    "planner_prompt",
]
