// Forms of the participant pages: sent once, errors in focus, the ID code copied on request.

/** Disable a form's buttons once it is sent, so a double click cannot submit it twice. */
function sendOnce(form) {
  form.addEventListener("submit", (event) => {
    if (form.dataset.sent) {
      event.preventDefault();
      return;
    }
    form.dataset.sent = "1";
    const submitter = event.submitter;
    if (submitter && submitter.name) {
      // A disabled button's value is not sent, so it travels in a hidden field.
      const field = document.createElement("input");
      field.type = "hidden";
      field.name = submitter.name;
      field.value = submitter.value;
      form.append(field);
    }
    for (const button of form.querySelectorAll("button")) {
      button.disabled = true;
      button.setAttribute("aria-disabled", "true");
      if (button === submitter && button.dataset.saving) button.textContent = button.dataset.saving;
    }
  });
}

/** Show how many characters a text answer may still have. */
function countCharacters(area) {
  const note = document.createElement("p");
  note.className = "hint";
  note.setAttribute("aria-live", "polite");
  area.after(note);
  const update = () => {
    const left = Number(area.maxLength) - area.value.length;
    note.textContent = area.dataset.left.replace("{n}", String(left));
  };
  area.addEventListener("input", update);
  update();
}

function copyCode(button) {
  button.addEventListener("click", async () => {
    const text = document.querySelector(button.dataset.copy)?.textContent?.trim() ?? "";
    try {
      await navigator.clipboard.writeText(text);
    } catch {
      const range = document.createRange();
      range.selectNodeContents(document.querySelector(button.dataset.copy));
      getSelection().removeAllRanges();
      getSelection().addRange(range);
    }
    const status = button.parentElement.querySelector(".copied");
    if (status) status.textContent = button.dataset.copied;
  });
}

/** Keep what was typed into a form's text fields until the server has taken it: a refused
 * submission comes back as a new page, whose text fields the server may not fill in (a cookie
 * holds only so much), and these refill the ones it left empty. */
function keepTyped(form) {
  const key = `coachable-typed:${form.getAttribute("action")}`;
  const fields = () => form.querySelectorAll("textarea[name], input[type=text][name]");
  form.addEventListener("submit", () => {
    const typed = {};
    for (const field of fields()) if (field.value) typed[field.name] = field.value;
    sessionStorage.setItem(key, JSON.stringify(typed));
  });
  const typed = JSON.parse(sessionStorage.getItem(key) ?? "{}");
  if (!document.getElementById("error-summary")) {
    sessionStorage.removeItem(key);
    return;
  }
  for (const field of fields()) {
    if (!field.value && typed[field.name]) field.value = typed[field.name];
  }
}

document.querySelectorAll("form.questionnaire").forEach(keepTyped);
document.querySelectorAll("form.once").forEach(sendOnce);
document.querySelectorAll("textarea[data-left]").forEach(countCharacters);
document.querySelectorAll("[data-copy]").forEach(copyCode);
document.getElementById("error-summary")?.focus();
