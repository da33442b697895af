"""A reader of the ``.dpomdp`` text format for a user's own Dec-POMDP (docs/SPEC.md §2.8), written from the format's
description (the Dec-POMDP extension of Cassandra's POMDP file format used by MADP and the Dec-POMDP repository).

A file is a list of statements, each starting on a line with its keyword:

* ``agents: N`` (or the agents' names), ``discount: γ``, ``values: reward|cost``;
* ``states: N`` (or names); ``start:`` followed by a distribution over the states, ``uniform``, one state (name or
  index), or ``start include: <states>`` / ``start exclude: <states>`` (uniform over those included);
* ``actions:`` and ``observations:`` followed by one line per agent: a count or the names;
* ``T: <a₁ … aₙ> : <s> : <s′> : p``, ``T: <a₁ … aₙ> : <s> :`` followed by the row over s′, or ``T: <a₁ … aₙ> :``
  followed by the |S| × |S| matrix, ``identity`` or ``uniform``;
* ``O: <a₁ … aₙ> : <s′> : <o₁ … oₙ> : p``, ``O: <a₁ … aₙ> : <s′> :`` followed by the row over joint observations,
  or ``O: <a₁ … aₙ> :`` followed by the |S| × |Ω| matrix or ``uniform``;
* ``R: <a₁ … aₙ> : <s> : <s′> : <o₁ … oₙ> : r``, or with ``<s′> :`` a row over joint observations, or with
  ``<s> :`` an |S| × |Ω| matrix.

An index position may be ``*`` (every value), a name or a number; a joint action or observation may also be one
joint index (the first agent most significant). Later statements overwrite earlier ones. ``#`` starts a comment.
Rewards that depend on s′ or o are reduced to R(s, a) = Σ T·O·r. A file that does not parse is refused with its
line and the reason; one whose distributions do not sum to 1 with the distribution's index.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import torch

from dectl.schema import ConfigError
from envs.explicit_models import ExplicitModel, strides

_LABEL = re.compile(r"^\s*[A-Za-z][\w -]*:")
"""A line that starts like a statement (a label and a colon)."""
KEYWORDS = ("agents", "discount", "values", "states", "start", "actions", "observations", "T", "O", "R")
_STATEMENT = re.compile(r"^\s*(agents|discount|values|states|start(?:\s+include|\s+exclude)?|actions|observations|"
                        r"T|O|R)\s*:(.*)$")


class _Reader:
    def __init__(self, path: str):
        self.path = path
        self.agents: list[str] = []
        self.gamma, self.sign = 1.0, 1.0
        self.states: list[str] = []
        self.actions: list[list[str]] = []
        self.observations: list[list[str]] = []
        self.start_spec: tuple[int, str, list[str]] | None = None
        self.pending: list[tuple[int, str, list[str], list[str]]] = []  # T/O/R after the declarations

    def fail(self, line: int, reason: str):
        raise ConfigError(f"{self.path}:{line}: {reason}.")

    # ------------------------------------------------------------------ statements
    def statements(self, text: str):
        """(line, keyword, the rest of its line, the lines that follow until the next statement)."""
        current = None
        for number, raw in enumerate(text.splitlines(), 1):
            line = raw.split("#", 1)[0].rstrip()
            if not line.strip():
                continue
            match = _STATEMENT.match(line)
            if not match and _LABEL.match(line):
                self.fail(number, f"{line.split(':', 1)[0].strip()!r} is no statement of the format "
                                  f"({', '.join(KEYWORDS)})")
            if match:
                if current:
                    yield current
                current = (number, " ".join(match.group(1).split()), match.group(2).strip(), [])
            elif current is None:
                self.fail(number, f"expected a statement ({', '.join(KEYWORDS)}), got {line.strip()!r}")
            else:
                current[3].append(line.strip())
        if current:
            yield current

    def read(self, text: str) -> None:
        for number, key, rest, body in self.statements(text):
            if key in ("T", "O", "R"):
                self.pending.append((number, key, [p.strip() for p in rest.split(":")], body))
            elif key == "agents":
                self.agents = self._names(number, rest, "agents")
            elif key == "discount":
                self.gamma = self._number(number, rest, "discount")
            elif key == "values":
                if rest not in ("reward", "cost"):
                    self.fail(number, f"values must be reward or cost, got {rest!r}")
                self.sign = -1.0 if rest == "cost" else 1.0
            elif key == "states":
                self.states = self._names(number, " ".join([rest, *body]), "states")
            elif key.startswith("start"):
                self.start_spec = (number, key, " ".join([rest, *body]).split())
            else:
                lines = ([rest] if rest else []) + body
                if len(lines) != len(self.agents):
                    self.fail(number, f"{key} needs one line per agent ({len(self.agents)}), got {len(lines)}")
                target = self.actions if key == "actions" else self.observations
                target[:] = [self._names(number, entry, key) for entry in lines]
        for key, value in (("agents", self.agents), ("states", self.states), ("actions", self.actions),
                           ("observations", self.observations)):
            if not value:
                self.fail(1, f"the file declares no {key}")

    def _number(self, line: int, text: str, what: str) -> float:
        try:
            return float(text)
        except ValueError:
            self.fail(line, f"{what} must be a number, got {text!r}")

    def _names(self, line: int, text: str, what: str) -> list[str]:
        tokens = text.split()
        if len(tokens) == 1 and tokens[0].isdigit():
            count = int(tokens[0])
            if count < 1:
                self.fail(line, f"{what} must be at least 1")
            return [str(i) for i in range(count)]
        if not tokens:
            self.fail(line, f"{what} is empty")
        return tokens

    # ------------------------------------------------------------------ indices
    def _one(self, line: int, token: str, names: list[str], what: str) -> list[int]:
        if token == "*":
            return list(range(len(names)))
        if token in names:
            return [names.index(token)]
        if token.isdigit() and int(token) < len(names):
            return [int(token)]
        self.fail(line, f"{token!r} names no {what} (known: {', '.join(names)})")

    def _joint(self, line: int, spec: str, per_agent: list[list[str]], what: str) -> list[int]:
        tokens, sizes = spec.split(), [len(n) for n in per_agent]
        total = math.prod(sizes)
        if len(tokens) == 1 and len(per_agent) > 1:
            if tokens[0] == "*":
                return list(range(total))
            if tokens[0].isdigit() and int(tokens[0]) < total:
                return [int(tokens[0])]
        if len(tokens) != len(per_agent):
            self.fail(line, f"a joint {what} needs {len(per_agent)} entries, got {spec!r}")
        out = [0]
        for token, names, stride in zip(tokens, per_agent, strides(tuple(sizes)), strict=True):
            out = [o + i * stride for o in out for i in self._one(line, token, names, f"{what}")]
        return out

    def _row(self, line: int, body: list[str], width: int, what: str) -> torch.Tensor:
        values = " ".join(body).split()
        if values == ["uniform"]:
            return torch.full((width,), 1.0 / width, dtype=torch.float64)
        if len(values) != width:
            self.fail(line, f"{what} needs {width} numbers, got {len(values)}")
        return torch.tensor([self._number(line, v, what) for v in values], dtype=torch.float64)

    def _matrix(self, line: int, body: list[str], rows: int, cols: int, what: str) -> torch.Tensor:
        values = " ".join(body).split()
        if values == ["uniform"]:
            return torch.full((rows, cols), 1.0 / cols, dtype=torch.float64)
        if values == ["identity"] and rows == cols:
            return torch.eye(rows, dtype=torch.float64)
        if len(values) != rows * cols:
            self.fail(line, f"{what} needs a {rows} × {cols} matrix, got {len(values)} numbers")
        return torch.tensor([self._number(line, v, what) for v in values], dtype=torch.float64).view(rows, cols)

    # ------------------------------------------------------------------ the model
    def start(self) -> torch.Tensor:
        S = len(self.states)
        if self.start_spec is None:
            return torch.full((S,), 1.0 / S, dtype=torch.float64)
        line, key, tokens = self.start_spec
        if key == "start" and tokens == ["uniform"]:
            return torch.full((S,), 1.0 / S, dtype=torch.float64)
        if key == "start" and len(tokens) == 1:
            b0 = torch.zeros(S, dtype=torch.float64)
            b0[self._one(line, tokens[0], self.states, "state")] = 1.0
            return b0
        if key == "start":
            return self._row(line, tokens, S, "start")
        chosen = {i for token in tokens for i in self._one(line, token, self.states, "state")}
        if key.endswith("exclude"):
            chosen = set(range(S)) - chosen
        if not chosen:
            self.fail(line, "start excludes every state")
        b0 = torch.zeros(S, dtype=torch.float64)
        b0[sorted(chosen)] = 1.0 / len(chosen)
        return b0

    def tensors(self):
        S = len(self.states)
        A = math.prod(len(a) for a in self.actions)
        W = math.prod(len(o) for o in self.observations)
        T = torch.zeros(S, A, S, dtype=torch.float64)
        O = torch.zeros(A, S, W, dtype=torch.float64)  # noqa: E741
        R = torch.zeros(S, A, S, W, dtype=torch.float64)
        for line, key, parts, body in self.pending:
            if key == "T":
                self._transition(line, parts, body, T, S)
            elif key == "O":
                self._observation(line, parts, body, O, S, W)
            else:
                self._reward(line, parts, body, R, S, W)
        return T, O, R

    def _split(self, line: int, parts: list[str], lengths: tuple[int, ...], key: str) -> list[str]:
        """The statement's index fields; a trailing empty field means the values follow on the next lines."""
        fields = parts[:-1] if parts and parts[-1] == "" else parts
        if len(fields) not in lengths:
            self.fail(line, f"a {key} statement has {len(fields)} ':'-separated fields, expected one of "
                            f"{', '.join(map(str, lengths))}")
        return fields

    def _transition(self, line, parts, body, T, S):
        fields = self._split(line, parts, (1, 2, 4), "T")
        actions = self._joint(line, fields[0], self.actions, "action")
        if len(fields) == 4:
            for s in self._one(line, fields[1], self.states, "state"):
                for s2 in self._one(line, fields[2], self.states, "state"):
                    T[s, actions, s2] = self._number(line, fields[3], "probability")
        elif len(fields) == 2:
            row = self._row(line, body, S, "a transition row")
            for s in self._one(line, fields[1], self.states, "state"):
                T[s, actions] = row
        else:
            T[:, actions] = self._matrix(line, body, S, S, "a transition matrix").unsqueeze(1)

    def _observation(self, line, parts, body, O, S, W):  # noqa: E741
        fields = self._split(line, parts, (1, 2, 4), "O")
        actions = self._joint(line, fields[0], self.actions, "action")
        if len(fields) == 4:
            for s2 in self._one(line, fields[1], self.states, "state"):
                for o in self._joint(line, fields[2], self.observations, "observation"):
                    O[actions, s2, o] = self._number(line, fields[3], "probability")
        elif len(fields) == 2:
            row = self._row(line, body, W, "an observation row")
            for s2 in self._one(line, fields[1], self.states, "state"):
                O[actions, s2] = row
        else:
            O[actions] = self._matrix(line, body, S, W, "an observation matrix")

    def _reward(self, line, parts, body, R, S, W):
        fields = self._split(line, parts, (2, 3, 5), "R")
        actions = self._joint(line, fields[0], self.actions, "action")
        states = self._one(line, fields[1], self.states, "state")
        if len(fields) == 5:
            value = self._number(line, fields[4], "reward")
            for s in states:
                for s2 in self._one(line, fields[2], self.states, "state"):
                    for o in self._joint(line, fields[3], self.observations, "observation"):
                        R[s, actions, s2, o] = value
        elif len(fields) == 3:
            row = self._row(line, body, W, "a reward row")
            for s in states:
                for s2 in self._one(line, fields[2], self.states, "state"):
                    R[s, actions, s2] = row
        else:
            matrix = self._matrix(line, body, S, W, "a reward matrix")
            for s in states:
                R[s, actions] = matrix


def read_dpomdp(path: str | Path, *, horizon: int, finite: bool = True, gamma: float | None = None) -> ExplicitModel:
    """The model of a ``.dpomdp`` file (module docstring); ``gamma`` overrides the file's discount."""
    path = str(path)
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise ConfigError(f"{path} cannot be read ({err.strerror}).") from None
    reader = _Reader(path)
    reader.read(text)
    T, O, R4 = reader.tensors()  # noqa: E741
    R = reader.sign * (T.unsqueeze(-1) * O.unsqueeze(0) * R4).sum((2, 3))  # Σ_{s′,o} T(s′|s,a) O(o|a,s′) r
    discount = reader.gamma if gamma is None else gamma
    if not finite and discount >= 1.0:
        raise ConfigError(f"{path}: an infinite-horizon problem needs a discount below 1 (the file says {discount}).")
    model = ExplicitModel(reader.start(), T, O, R, tuple(len(a) for a in reader.actions),
                          tuple(len(o) for o in reader.observations), discount, finite, horizon, tuple(reader.states),
                          tuple(tuple(a) for a in reader.actions), tuple(tuple(o) for o in reader.observations))
    model.check(path)
    return model
