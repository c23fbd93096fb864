// Inline SVG icons of the training page, by the names the envs give their actions.

const PATHS = {
  "arrow-left": "M20 12H5M11 5l-7 7 7 7",
  "arrow-right": "M4 12h15M13 5l7 7-7 7",
  "arrow-up": "M12 20V5M5 11l7-7 7 7",
  "arrow-down": "M12 4v15M5 13l7 7 7-7",
  "thumb-up":
    "M7 11v9H4v-9h3zm0 0l4-8c1.7 0 3 1.3 3 3v3h5a2 2 0 0 1 2 2.3l-1.3 7A2 2 0 0 1 17.7 20H7",
  "thumb-down":
    "M7 13V4H4v9h3zm0 0l4 8c1.7 0 3-1.3 3-3v-3h5a2 2 0 0 0 2-2.3l-1.3-7A2 2 0 0 0 17.7 4H7",
  stop: "M5.6 5.6l12.8 12.8M21 12a9 9 0 1 1-18 0 9 9 0 0 1 18 0z",
  reset: "M4 4v6h6M4.6 15a8 8 0 1 0 1.9-8.3L4 10",
  flag: "M5 21V4M5 4h11l-2 4 2 4H5",
  check: "M4 12l5 5L20 6",
};

/** An SVG element for ``name`` (a filled dot for "dot" and for a name without a drawing),
 * hidden from screen readers. */
export function icon(name) {
  const ns = "http://www.w3.org/2000/svg";
  const svg = document.createElementNS(ns, "svg");
  svg.setAttribute("viewBox", "0 0 24 24");
  svg.setAttribute("aria-hidden", "true");
  svg.setAttribute("focusable", "false");
  svg.classList.add("icon");
  if (name === "dot" || !(name in PATHS)) {
    const circle = document.createElementNS(ns, "circle");
    circle.setAttribute("cx", "12");
    circle.setAttribute("cy", "12");
    circle.setAttribute("r", "4.5");
    circle.setAttribute("fill", "currentColor");
    svg.append(circle);
    return svg;
  }
  const path = document.createElementNS(ns, "path");
  path.setAttribute("d", PATHS[name]);
  path.setAttribute("fill", "none");
  path.setAttribute("stroke", "currentColor");
  path.setAttribute("stroke-width", "2.2");
  path.setAttribute("stroke-linecap", "round");
  path.setAttribute("stroke-linejoin", "round");
  svg.append(path);
  return svg;
}
