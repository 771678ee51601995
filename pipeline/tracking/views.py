"""Saved Runs views of the MLflow UI: which columns, filter, grouping and charts a study opens with.
"""

import json
from dataclasses import dataclass, field

VIEW_TAG_PREFIX = "mlflow.sharedViewState."


@dataclass
class View:
    """A saved Runs view of the experiment (the UI's "Views" menu; link ``?viewStateShareKey=<key>``).

    ``columns`` are the UI's column keys, e.g. ``"metrics.`rmse`"``, ``"params.`variant`"``,
    ``"attributes.`Duration`"``; ``group_by`` a param whose values group the rows (nested runs then show as
    rows of their group: a shared view cannot open a parent run, MLflow keeps that per user).
    """

    key: str
    name: str
    columns: list
    order_by: str = None
    ascending: bool = True
    search: str = ""
    bar_charts: list = field(default_factory=list)
    group_by: str = None

    def state(self):
        state = {"selectedColumns": list(self.columns), "searchFilter": self.search, "runsHiddenMode": "SHOW_ALL"}
        if self.order_by:
            state.update(orderByKey=self.order_by, orderByAsc=self.ascending)
        if self.group_by:
            state["groupBy"] = {"aggregateFunction": "average",
                                "groupByKeys": [{"mode": "param", "groupByData": self.group_by}]}
        if self.bar_charts:
            section = f"{self.key}-section"
            state["compareRunSections"] = [{"uuid": section, "name": self.name, "display": True, "isReordered": False,
                                            "deleted": False, "isExpanded": True}]
            state["compareRunCharts"] = [{"uuid": f"{self.key}-{m}", "type": "BAR", "metricKey": m,
                                          "metricSectionId": section, "isGenerated": False, "deleted": False,
                                          "runsCountToCompare": 50} for m in self.bar_charts]
            state["isAccordionReordered"] = True
        return state

    def tag(self, now_ms):
        """The experiment tag in the envelope the UI's own "Save view" writes."""
        return VIEW_TAG_PREFIX + self.key, json.dumps({"name": self.name, "createdAt": now_ms,
                                                       "state": json.dumps(self.state())})


def metric_column(name):
    return f"metrics.`{name}`"


def param_column(name):
    return f"params.`{name}`"


def tag_column(name):
    return f"tags.`{name}`"


def attribute_column(name):
    return f"attributes.`{name}`"
