"""VLM planning and judging for autonomous play (Gemini or any OpenAI-compatible server).

``make_planner(name, ...)`` / ``make_judge(name, ...)`` build them; :class:`VLMSettings` holds
their knobs (time limits, retries, image size and format, cameras). Every reply and error
carries a :class:`~tether.interfaces.CallStats`. The SDKs are imported only when a client is
built, so ``import tether.vlm`` works without them. :mod:`tether.vlm.standin` is a local test
peer that answers like an imperfect VLM; it is never used unless a test or a user starts it.
"""

from tether.vlm.backends import VLMJudge, VLMPlanner, make_judge, make_planner
from tether.vlm.clients import GEMINI_DEFAULT_MODEL, GeminiClient, OpenAIClient, VLMClient
from tether.vlm.errors import (
    VLMConfigError,
    VLMConnectionError,
    VLMError,
    VLMHTTPError,
    VLMInputError,
    VLMReplyError,
    VLMTimeoutError,
)
from tether.vlm.parsing import parse_plan, parse_verdict
from tether.vlm.prompts import evaluator_prompt, letters, planner_prompt
from tether.vlm.settings import JUDGE_SETTINGS, PLANNER_SETTINGS, VLMSettings

__all__ = [
    "GEMINI_DEFAULT_MODEL",
    "JUDGE_SETTINGS",
    "PLANNER_SETTINGS",
    "GeminiClient",
    "OpenAIClient",
    "VLMClient",
    "VLMConfigError",
    "VLMConnectionError",
    "VLMError",
    "VLMHTTPError",
    "VLMInputError",
    "VLMJudge",
    "VLMPlanner",
    "VLMReplyError",
    "VLMSettings",
    "VLMTimeoutError",
    "evaluator_prompt",
    "letters",
    "make_judge",
    "make_planner",
    "parse_plan",
    "parse_verdict",
    "planner_prompt",
]
