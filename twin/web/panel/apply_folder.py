"""A folder's option fields and their Apply button: the one place where the page builds a field
from the option table, refuses what is typed, shows the values in use again and marks "values
typed, not applied".

Each field takes its label, unit, range, step and hint from its ``Option`` (``twin.run.options``);
nothing about an option is written here. Apply builds the scenario the fields describe over the one
in use; when that is refused, every field that is refused on its own is named (in the page's
words: the field's label), the fields go back to the values in use and nothing changes. Either
way the fields are sent to the pages again afterwards: a number field emptied, or given letters,
on a page sends nothing, so the server keeps the last number, and Apply used that value while the
page showed a blank field.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import viser

from twin.model.errors import RangeError, ScenarioError
from twin.run.option import Option
from twin.run.options import option_for_field, scenario_from_values, spelled
from twin.run.scenario import Scenario
from twin.web.panel.context import PanelContext, client_of
from twin.web.panel.words import unbroken

__all__ = ["ApplyFolder", "number_field", "page_words", "UNAPPLIED", "RESHOW_GAP_S"]

UNAPPLIED = "values typed, not applied yet"
"""Added to an Apply button's label while its folder holds values typed but not applied."""
RESHOW_GAP_S = 0.2
"""Between a field's passing empty value and its own when it is shown again [s]: long enough for
the page to draw the empty one."""

Applied = Callable[[Scenario, Scenario, viser.ClientHandle | None], None]
"""after(old, new, client): what a folder does once its values were applied."""


def _range_label(opt: Option) -> str:
    """The accepted values as a field's label shows them, '[0, 0.95]' or '(0, 100]' (the label
    has the unit); a field where 0 unsets the value starts at 0."""
    assert opt.range is not None
    body = opt.range.text().split("in ", 1)[1]
    body = body[: body.rindex("]") + 1]
    return "[0" + body[body.index(",") :] if opt.zero_means else body


def page_words(e: ScenarioError) -> str:
    """A scenario error in the page's words (the field's label for the option's name); a field
    where 0 unsets the value says the range its label shows, '[0, 3600] s (0: the whole
    course)', not the command line's '(0, 3600] s'."""
    o = option_for_field(e.field)
    if isinstance(e, RangeError) and o is not None and o.zero_means and o.range is not None:
        unit = f" {o.range.unit}" if o.range.unit else ""
        return (
            f"{o.label} must be in {_range_label(o)}{unit} (0: {o.zero_means}), got {e.value_text}"
        )
    return spelled(e, lambda o: o.label)


def number_field(gui: Any, opt: Option, value: float) -> Any:
    """A number field of an option, showing its documented range; no client-side clamping
    (refused on Apply), and enough decimals that a typed decimal point is never dropped."""
    zero = f" (0: {opt.zero_means})" if opt.zero_means else ""
    label = f"{opt.shown_label}{zero}, {unbroken(_range_label(opt))}"
    # A float initial value: viser casts what the page sends to the initial value's type, and
    # an int would silently turn 2.5 into 2.
    h = gui.add_number(
        label, float(value), step=opt.increment, hint=f"{opt.help}; {opt.range_text()}"
    )
    h.precision = 6
    return h


def _shown(opt: Option, sc: Scenario) -> Any:
    """The option's value as its field shows it (an unset one as 0 or the course's own)."""
    v = opt.get(sc)
    if v is None:
        return 0.0 if opt.zero_means else float(opt.page_unset or 0.0)
    return tuple(float(x) for x in v) if isinstance(v, tuple) else float(v)


class ApplyFolder:
    """Fields of some options (one each; a vector's parts three to a field) and their Apply
    button, inside the GUI folder being built."""

    def __init__(
        self,
        ctx: PanelContext,
        gui: Any,
        opts: Sequence[Option],
        sc: Scenario,
        label: str,
        topic: str,
        after: Applied,
        *,
        base: Callable[[Scenario], Scenario] = lambda sc: sc,
        shown_what: str = "the fields show the values",
        before_button: Callable[[], None] | None = None,
    ) -> None:
        """opts: the options, in the folder's order; sc: the scenario the fields start from;
        label: the Apply button's; topic: the notifications' subject ('Errors'); after: what
        the folder does once applied; base: the scenario the typed values apply over, from the
        one in use (the Timing folder's chosen profile); before_button: adds widgets between
        the fields and the button."""
        self.ctx, self.options, self.label, self.topic = ctx, tuple(opts), label, topic
        self.after, self.base, self.shown_what = after, base, shown_what
        self.fields: dict[str, list[Any]] = {}
        for opt in self.options:
            self.fields[opt.name] = self._make(gui, opt, sc)
        if before_button is not None:
            before_button()
        self.button = gui.add_button(label)
        self.button.on_click(self._reshowing(self._apply))
        for hs in self.fields.values():
            for h in hs:
                h.on_update(self._typed_callback)
        ctx.on_marks.append(self.mark)

    @staticmethod
    def _make(gui: Any, opt: Option, sc: Scenario) -> list[Any]:
        if opt.kind != "numbers":
            return [number_field(gui, opt, _shown(opt, sc))]
        value = _shown(opt, sc)
        out = []
        for i in range(0, len(opt.parts), 3):
            parts = opt.parts[i : i + 3]
            rng = parts[0][1]
            body = rng.text().split("in ", 1)[1].rsplit(" ", 1)[0] if rng.unit else rng.text()
            label = (
                f"{opt.label} {', '.join(n for n, _ in parts)} [{rng.unit}], each in "
                + unbroken(body)
            )
            step = opt.part_steps[i] if opt.part_steps else opt.increment
            out.append(gui.add_vector3(label, tuple(value[i : i + 3]), step=step))
        return out

    # ------------------------------------------------------------------ values
    def typed(self) -> dict[str, Any]:
        """What the fields hold, by option (a vector as one tuple)."""
        out: dict[str, Any] = {}
        for opt in self.options:
            hs = self.fields[opt.name]
            if opt.kind == "numbers":
                out[opt.name] = tuple(float(v) for h in hs for v in h.value)
            else:
                out[opt.name] = float(hs[0].value)
        return out

    def in_use(self, sc: Scenario) -> dict[str, Any]:
        """The values in use, as the fields show them."""
        return {opt.name: _shown(opt, sc) for opt in self.options}

    def show(self, sc: Scenario) -> None:
        """Put the values in use back into the fields."""
        with self.ctx.synced():
            for opt in self.options:
                v = _shown(opt, sc)
                hs = self.fields[opt.name]
                if opt.kind == "numbers":
                    for j, h in enumerate(hs):
                        h.value = tuple(v[3 * j : 3 * j + 3])
                else:
                    hs[0].value = v

    def handles(self) -> list[Any]:
        """Every field, in order."""
        return [h for hs in self.fields.values() for h in hs]

    def unapplied(self, sc: Scenario) -> bool:
        """The fields hold values other than those in use."""
        typed, in_use = self.typed(), self.in_use(sc)
        a = np.concatenate([np.ravel(np.asarray(typed[k], float)) for k in typed])
        b = np.concatenate([np.ravel(np.asarray(in_use[k], float)) for k in typed])
        return not np.allclose(a, b, rtol=1e-9, atol=1e-9)

    def mark(self) -> None:
        """The button's label says when the folder holds values typed but not applied."""
        sc = self.ctx.s.settings.scenario  # one read of an immutable value: no lock needed
        want = f"{self.label}: {UNAPPLIED}" if self.unapplied(sc) else self.label
        if self.button.label != want:
            self.button.label = want

    def scenario_with(self, sc: Scenario, typed: dict[str, Any]) -> Scenario:
        """The scenario the typed values describe over ``base(sc)`` (``ScenarioError``)."""
        unset = [o for o in self.options if o.zero_means and typed[o.name] == 0]
        values = {k: v for k, v in typed.items() if not any(o.name == k for o in unset)}
        new = scenario_from_values(values, base=self.base(sc))
        for o in unset:
            new = o.put(new, None, {})
        return new

    def refusals(self, sc: Scenario, typed: dict[str, Any], first: ScenarioError) -> str:
        """Every field refused on its own (each typed value over the values in use), not only
        the first; the combination's own refusal when no field is refused alone."""
        said = []
        in_use = self.in_use(sc)
        for name, v in typed.items():
            try:
                self.scenario_with(sc, {**in_use, name: v})
            except ScenarioError as e:
                said.append(page_words(e))
        return "; ".join(dict.fromkeys(said)) or page_words(first)

    # ------------------------------------------------------------------ callbacks
    def _typed_callback(self, _: Any) -> None:
        if not self.ctx.syncing:
            self.ctx.mark_unapplied()

    def _apply(self, event: Any) -> None:
        s = self.ctx.s
        client = client_of(event)
        typed = self.typed()
        try:
            with s.lock:
                old = s.settings.scenario
                new = self.scenario_with(old, typed)
                s.settings.scenario = new
        except ScenarioError as e:
            self.show(old)
            self.ctx.refuse(client, self.topic, self.refusals(old, typed, e), self.shown_what)
            self.refused(old)
            return
        self.after(old, new, client)

    def refused(self, sc: Scenario) -> None:
        """Also shown again after a refusal (a folder with more than its fields overrides it)."""

    def _reshowing(self, handler: Callable[[Any], None]) -> Callable[[Any], None]:
        """An Apply handler that shows its fields again when it is done, applied or refused;
        one Apply at a time, so none reads a field's passing value."""

        @functools.wraps(handler)
        def reshown(event: Any) -> None:
            with self.ctx.apply_lock:
                try:
                    handler(event)
                finally:
                    reshow(self.ctx, self.handles())

        return reshown


def reshow(ctx: PanelContext, fields: Sequence[Any]) -> None:
    """Send each field's value to the pages again (by way of no number first: viser sends only a
    changed value, and a number near the value would be shown rounded and echoed back as the
    value), so a blank field shows what was used. A field typed in meanwhile keeps what was
    typed."""
    values = [h.value for h in fields]
    with ctx.synced():
        for h, v in zip(fields, values, strict=True):
            h.value = tuple(math.nan for _ in v) if isinstance(v, tuple) else math.nan
    # Apart from the values that follow: viser merges a field's updates in one message, and
    # the page takes those of one frame together.
    ctx.server.flush()
    time.sleep(RESHOW_GAP_S)
    with ctx.synced():
        for h, v in zip(fields, values, strict=True):
            # Not typed in meanwhile: still the passing value, or v echoed by the page.
            now = np.asarray(h.value, float)
            if np.all(np.isnan(now) | np.isclose(now, v, rtol=1e-9, atol=1e-12)):
                h.value = v
    ctx.mark_unapplied()
