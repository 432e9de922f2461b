"""The names of the post-processing filters (`filters.PostConfig.kind`), apart from the filters:
the CLI's parser lists them without importing numpy or pydantic."""
from __future__ import annotations

from typing import Literal, get_args

PostKind = Literal["ema", "grammar"]
POST_KINDS: tuple[str, ...] = get_args(PostKind)
