/* Kinopsis trial page: one trial at a time over the participant JSON API.
 *
 * The answer form stays disabled until the clip fires `ended`; only then is
 * watched_to_end sent, and response_ms is measured from that unlock to the submit.
 * Network failures are retried with back-off; refusals (4xx) are shown as they come.
 */
(function () {
  "use strict";

  var config = JSON.parse(document.getElementById("kinopsis-config").textContent);
  var $ = function (id) { return document.getElementById(id); };
  var intro = $("intro"), trialScreen = $("trial"), failure = $("failure");
  var video = $("clip"), playButton = $("play-button"), watchStatus = $("watch-status");
  var form = $("answer-form"), fields = $("answer-fields"), formError = $("form-error");
  var submitButton = $("submit-button"), progressText = $("progress-text"), progressBar = $("progress-bar");
  var preloadBox = $("preload");

  var trial = null;        // the trial being answered (API payload)
  var unlockedAt = null;   // performance.now() when the form unlocked
  var watched = false;     // the clip fired `ended` after playing through
  var furthest = 0;        // furthest time played, to undo any seek forward
  var retryAction = null;

  function show(screen) {
    [intro, trialScreen, failure].forEach(function (s) { s.hidden = s !== screen; });
  }

  function fail(message, action) {
    $("failure-text").textContent = message;
    retryAction = action;
    show(failure);
    $("retry-button").focus();
  }

  /* fetch JSON; retry network failures and 5xx with back-off; resolve {status, body}. */
  function api(url, options, attempt) {
    attempt = attempt || 0;
    return fetch(url, Object.assign({ credentials: "same-origin", cache: "no-store" }, options))
      .then(function (response) {
        if (response.status >= 500) { throw new Error("server " + response.status); }
        return response.json().then(function (body) { return { status: response.status, body: body }; });
      })
      .catch(function (error) {
        if (attempt >= 5) { throw error; }
        watchStatus.textContent = "Connection problem; trying again…";
        return new Promise(function (resolve) { setTimeout(resolve, 500 * Math.pow(2, attempt)); })
          .then(function () { return api(url, options, attempt + 1); });
      });
  }

  function networkFailure(action) {
    return function () {
      fail("We could not reach the server. Check your connection, then try again. " +
           "Your answers so far are saved.", action);
    };
  }

  function loadNext() {
    api(config.nextUrl, { method: "GET" }).then(function (result) {
      if (result.status !== 200) {
        fail(result.body.error || "This session cannot continue.", loadNext);
        return;
      }
      if (result.body.done) {
        window.location.assign(config.doneUrl);
        return;
      }
      present(result.body.trial);
    }, networkFailure(loadNext));
  }

  function preload(urls) {
    var keep = {};
    (urls || []).forEach(function (url) { keep[url] = true; });
    Array.prototype.slice.call(preloadBox.children).forEach(function (v) {
      if (!keep[v.getAttribute("src")]) { v.removeAttribute("src"); v.load(); v.remove(); }
      else { delete keep[v.getAttribute("src")]; }
    });
    Object.keys(keep).forEach(function (url) {
      var v = document.createElement("video");
      v.muted = true;
      v.preload = "auto";
      v.src = url;
      preloadBox.appendChild(v);
    });
  }

  function present(next) {
    trial = next;
    watched = false;
    unlockedAt = null;
    furthest = 0;
    form.reset();
    fields.disabled = true;
    formError.hidden = true;
    submitButton.disabled = false;
    progressText.textContent = "Clip " + trial.position + " of " + trial.total;
    progressBar.max = trial.total;
    progressBar.value = trial.position - 1;
    watchStatus.textContent = "Watch the clip to the end; the questions unlock when it ends.";
    show(trialScreen);
    video.src = trial.clip_url;
    if (trial.poster_url) { video.poster = trial.poster_url; } else { video.removeAttribute("poster"); }
    play();
    preload(trial.preload);
  }

  function play() {
    playButton.hidden = true;
    var started = video.play();
    if (started && started.catch) {
      started.catch(function () {
        // Autoplay refused (e.g. a data-saver mode): one tap starts it.
        playButton.hidden = false;
        playButton.focus();
      });
    }
  }

  function unlock() {
    if (!trial || watched) { return; }
    watched = true;
    fields.disabled = false;
    unlockedAt = performance.now();
    watchStatus.textContent = "Now answer the three questions.";
    var first = form.querySelector("input[name=emotion]");
    first.focus({ preventScroll: true });
    var calm = window.matchMedia && window.matchMedia("(prefers-reduced-motion: reduce)").matches;
    form.scrollIntoView({ behavior: calm ? "auto" : "smooth", block: "start" });
  }

  video.addEventListener("timeupdate", function () {
    if (!video.seeking && video.currentTime > furthest) { furthest = video.currentTime; }
  });
  video.addEventListener("seeking", function () {
    // No skipping ahead (e.g. through a browser's "show controls" menu).
    if (video.currentTime > furthest + 0.25) { video.currentTime = furthest; }
  });
  video.addEventListener("ended", unlock);
  video.addEventListener("error", function () {
    if (trial) { fail("The clip could not be loaded.", function () { present(trial); }); }
  });
  video.addEventListener("contextmenu", function (e) { e.preventDefault(); });
  playButton.addEventListener("click", play);

  function checked(name) {
    var input = form.querySelector("input[name=" + name + "]:checked");
    return input ? input.value : null;
  }

  form.addEventListener("submit", function (event) {
    event.preventDefault();
    if (!watched || !trial) { return; }
    var emotion = checked("emotion"), valence = checked("valence"), arousal = checked("arousal");
    var missing = [];
    if (emotion === null) { missing.push("the emotion"); }
    if (valence === null) { missing.push("valence"); }
    if (arousal === null) { missing.push("arousal"); }
    if (missing.length) {
      formError.textContent = "Please answer: " + missing.join(", ") + ".";
      formError.hidden = false;
      var first = form.querySelector("fieldset[data-question=" +
        (emotion === null ? "emotion" : valence === null ? "valence" : "arousal") + "] input");
      first.focus();
      return;
    }
    var answer = {
      emotion: emotion,
      valence: parseInt(valence, 10),
      arousal: parseInt(arousal, 10),
      response_ms: Math.max(0, Math.round(performance.now() - unlockedAt)),
      watched_to_end: watched
    };
    send(trial, answer);
  });

  function send(current, answer) {
    submitButton.disabled = true;
    formError.hidden = true;
    api(config.submitBase + current.id, {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(answer)
    }).then(function (result) {
      if (result.status === 200 || result.status === 201) { loadNext(); return; }
      submitButton.disabled = false;
      if (result.status === 409) {
        // Answered elsewhere (another tab) or out of date: carry on from the server's state.
        fail(result.body.error || "This clip was already answered.", loadNext);
        return;
      }
      formError.textContent = result.body.error || "Your answer was not accepted.";
      formError.hidden = false;
    }, networkFailure(function () { show(trialScreen); send(current, answer); }));
  }

  /* Number keys as shortcuts: choose within the focused question (emotion by default). */
  document.addEventListener("keydown", function (event) {
    if (fields.disabled || event.altKey || event.ctrlKey || event.metaKey) { return; }
    if (!/^[0-9]$/.test(event.key)) { return; }
    var group = document.activeElement && document.activeElement.closest
      ? document.activeElement.closest("fieldset[data-question]") : null;
    var question = group ? group.getAttribute("data-question") : "emotion";
    var inputs = form.querySelectorAll("input[name=" + question + "]");
    var target = null;
    if (question === "emotion") {
      target = inputs[parseInt(event.key, 10) - 1] || null;
    } else {
      Array.prototype.forEach.call(inputs, function (i) { if (i.value === event.key) { target = i; } });
    }
    if (target) {
      event.preventDefault();
      target.checked = true;
      target.focus();
    }
  });

  $("start-button").addEventListener("click", loadNext);
  $("retry-button").addEventListener("click", function () {
    if (retryAction) { retryAction(); }
  });
  show(intro);
  $("start-button").focus();
})();
