"""The generated study report (reports/report.md) and the figures the stages write."""
