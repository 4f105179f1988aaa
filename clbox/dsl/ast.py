"""Syntax tree of a shape expression, exactly as written (names unresolved), every node with its span."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

from ..span import Span


@dataclass(frozen=True)
class Num:
    value: float
    span: Span


@dataclass(frozen=True)
class ParamRef:
    name: str  # without the '$'
    span: Span


@dataclass(frozen=True)
class Name:
    name: str
    span: Span


@dataclass(frozen=True)
class Kwarg:
    name: str
    value: "Node"
    span: Span  # of the keyword itself


@dataclass(frozen=True)
class Call:
    name: str
    args: tuple["Node", ...]
    kwargs: tuple[Kwarg, ...]
    span: Span
    name_span: Span


@dataclass(frozen=True)
class BinOp:
    op: str  # one of + - * / ^ | &
    left: "Node"
    right: "Node"
    span: Span


@dataclass(frozen=True)
class Neg:
    operand: "Node"
    span: Span


@dataclass(frozen=True)
class Let:
    name: str
    value: "Node"
    span: Span  # of the bound name


@dataclass(frozen=True)
class Program:
    lets: tuple[Let, ...]
    body: "Node"


Node: TypeAlias = Num | ParamRef | Name | Call | BinOp | Neg
