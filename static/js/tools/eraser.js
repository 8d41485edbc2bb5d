// Eraser tool (E): the brush's stroke with value 0, erasing glass from the selected
// instance (it must have glass: there is nothing to erase otherwise).

import { strokeTool } from "./brush.js";

export function eraserTool(ctx) {
  return strokeTool(ctx, {
    value: 0, name: "eraser", key: "e", label: "⌫ Eraser",
    title: "Eraser (E): erase glass from the selected instance",
  });
}
