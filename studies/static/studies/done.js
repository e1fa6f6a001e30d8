/* Completion page: copy the code to the clipboard. */
(function () {
  "use strict";
  var button = document.getElementById("copy-button");
  var status = document.getElementById("copy-status");
  var code = document.getElementById("completion-code");
  if (!button) { return; }
  button.addEventListener("click", function () {
    var text = button.getAttribute("data-code");
    var done = function () { status.textContent = "Copied."; };
    if (navigator.clipboard && window.isSecureContext) {
      navigator.clipboard.writeText(text).then(done, selectCode);
    } else {
      selectCode();
    }
  });
  function selectCode() {
    var range = document.createRange();
    range.selectNodeContents(code);
    var selection = window.getSelection();
    selection.removeAllRanges();
    selection.addRange(range);
    var copied = false;
    try { copied = document.execCommand("copy"); } catch (e) { copied = false; }
    status.textContent = copied ? "Copied." : "Selected: press Ctrl+C (or long-press) to copy.";
  }
})();
