// The annotate page's status line (#snap-info: "polygon closed: instance 1 ...", "snapped
// 2.0 px ..."): a message about the last action, so it goes when the next kind of work
// starts: the tool changes (body[data-tool], set by whichever tool module is active), or a
// stroke of the brush or eraser begins on the canvas.

const PAINTING = new Set(["brush", "eraser"]);

/** Clear `line` (an element) when the tool changes or a brush / eraser stroke starts on
 * `canvas`. Returns a function that stops it. */
export function clearStatusOnNewWork(line, canvas) {
  const clear = () => { line.textContent = ""; };
  let tool = document.body.dataset.tool || "points";
  const watch = new MutationObserver(() => {
    const now = document.body.dataset.tool || "points";
    if (now !== tool) { tool = now; clear(); }
  });
  watch.observe(document.body, { attributes: true, attributeFilter: ["data-tool"] });
  const onDown = (ev) => { if (ev.button === 0 && PAINTING.has(document.body.dataset.tool)) clear(); };
  canvas.addEventListener("pointerdown", onDown, true); // before the tool's own handler writes
  return () => { watch.disconnect(); canvas.removeEventListener("pointerdown", onDown, true); };
}
