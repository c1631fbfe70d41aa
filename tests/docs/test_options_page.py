"""docs/guide/options.md is what the option table gives, and names every option."""

from __future__ import annotations

from dataclasses import replace

from docs import gen_options
from twin.run.options import extra_option, option, options


def test_the_options_page_is_current() -> None:
    """The page on disk is what python -m docs.gen_options writes from today's table."""
    assert gen_options.PAGE.read_text() == gen_options.render(), (
        "docs/guide/options.md is stale: run python -m docs.gen_options"
    )


def test_every_option_is_on_the_page_with_its_flag_and_range() -> None:
    """Each option's key, flag and accepted range appear in the page."""
    page = gen_options.render()
    for o in options():
        assert f"| `{o.name}` |" in page
        assert o.flag in page
        if o.range is not None and not o.parts:
            assert o.range.text() in page, o.name


def test_a_new_option_goes_on_the_page() -> None:
    """An option added to the table is on the regenerated page, so the page cannot miss one."""
    new = replace(option("arm_error"), name="throwaway_gain", label="Throwaway", page=False)
    with extra_option(new):
        page = gen_options.render()
    assert "| `throwaway_gain` | <code>--throwaway-gain MM</code> | **Throwaway** [mm]" in page
    assert "throwaway" not in gen_options.render()
