"""RFC 9457 problem details."""

from __future__ import annotations

from pydantic import BaseModel, Field


class FieldError(BaseModel):
    loc: list[str | int] = Field(description="Path to the offending field, from the body root.")
    msg: str = Field(description="What is wrong with that field, in plain English.")


class Problem(BaseModel):
    type: str = Field(
        default="about:blank",
        description="URI reference of the problem type; 'about:blank': the status says it all.",
    )
    title: str = Field(description="Short summary: the HTTP status's reason phrase.")
    status: int = Field(description="The HTTP status code of the response.")
    detail: str = Field(description="Explanation of this occurrence of the problem.")
    errors: list[FieldError] | None = Field(
        default=None,
        description="For invalid input: each offending field and what is wrong; absent otherwise.",
    )
