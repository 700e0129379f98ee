// Inline formulas wider than the text column (long ones on a phone): MathJax 3
// does not break lines inside a formula, so the overflow would be cut off. Mark
// them; book.css makes a marked formula a block that scrolls.
(function () {
  function mark() {
    document.querySelectorAll('mjx-container:not([display="true"])').forEach(function (el) {
      var box = el.parentElement;
      while (box && getComputedStyle(box).display.indexOf("inline") === 0) box = box.parentElement;
      if (!box) return;
      var wide = el.classList.contains("sosvv-wide")
        ? el.scrollWidth > box.clientWidth
        : el.getBoundingClientRect().width > box.clientWidth;
      el.classList.toggle("sosvv-wide", wide);
    });
  }
  function whenTypeset(tries) {
    var mj = window.MathJax;
    if (mj && mj.startup && mj.startup.promise) {
      mj.startup.promise.then(mark);
    } else if (tries > 0) {
      setTimeout(function () { whenTypeset(tries - 1); }, 100);
    }
  }
  window.addEventListener("load", function () { whenTypeset(100); });
  window.addEventListener("resize", mark);
})();
