window.addEventListener("load", function () {
  for (const img of document.images) {
    img.dataset.loaded = img.complete && img.naturalWidth > 0 ? "yes" : "no";
  }
  document.body.dataset.ready = "yes";
});
