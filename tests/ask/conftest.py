"""The ask tests print the routing and answer accuracies they record."""


def pytest_terminal_summary(terminalreporter) -> None:  # type: ignore[no-untyped-def]
    """Report the routing and answer accuracies the ask tests record (`record_property("..._accuracy", ...)`)."""
    lines = [
        f"{report.nodeid.split('::')[-1]}: {name} {value}"
        for report in terminalreporter.stats.get("passed", []) + terminalreporter.stats.get("failed", [])
        if report.when == "call"
        for name, value in report.user_properties
        if name.endswith("_accuracy")
    ]
    if lines:
        terminalreporter.write_sep("-", "ask accuracy")
        for line in lines:
            terminalreporter.write_line(line)
