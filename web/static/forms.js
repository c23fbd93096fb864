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

document.querySelectorAll("form.once").forEach(sendOnce);
document.querySelectorAll("textarea[data-left]").forEach(countCharacters);
document.querySelectorAll("[data-copy]").forEach(copyCode);
document.getElementById("error-summary")?.focus();
