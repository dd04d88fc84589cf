// Shows the text that Tex4D nodes report in their UI result (sampler statistics, mesh summaries)
// as a read-only box on the node, replacing the previous run's text.
import { app } from "../../scripts/app.js";
import { ComfyWidgets } from "../../scripts/widgets.js";

const WIDGET_NAME = "tex4d_result_text";

app.registerExtension({
  name: "Tex4D.TextResults",
  async beforeRegisterNodeDef(nodeType, nodeData) {
    if (!nodeData.name.startsWith("Tex4D")) return;
    const onExecuted = nodeType.prototype.onExecuted;
    nodeType.prototype.onExecuted = function (message) {
      onExecuted?.apply(this, arguments);
      const lines = message?.text;
      if (!lines?.length) return;
      let widget = this.widgets?.find((w) => w.name === WIDGET_NAME);
      if (!widget) {
        widget = ComfyWidgets.STRING(this, WIDGET_NAME, ["STRING", { multiline: true }], app).widget;
        widget.inputEl.readOnly = true;
        widget.serialize = false;
      }
      widget.value = lines.join("\n");
      this.setDirtyCanvas(true, true);
    };
  },
});
