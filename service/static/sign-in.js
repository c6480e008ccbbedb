// rayduff web page: the sign-out button of a protected server (issue 23). Signing in is the
// plain HTML form at /sign-in (no script); this adds only the form that ends the session.
"use strict";

(function () {
  // isProtected of api.js: /health says whether this server signs browsers in (asked once)
  isProtected().then(isProtectedServer => {
    if (!isProtectedServer) return;
    const form = document.createElement("form");
    form.method = "post"; form.action = at("/sign-out"); form.id = "sign-out"; form.className = "sign-out";
    const button = document.createElement("button");
    button.type = "submit"; button.id = "sign-out-submit"; button.textContent = "sign out";
    form.append(button);
    document.querySelector("header").append(form);
  }, () => {});
})();
