// The inference worker's script: it runs the page's own wasm module, not a second one. The page
// sends one message, {glue, module}: the URL of its wasm-bindgen JavaScript (already in the
// browser's cache) and its compiled WebAssembly.Module. Instantiating it runs the app's `main`,
// which sees that it runs in a worker and serves forward passes (app/src/worker.rs).
self.onmessage = async (event) => {
  self.onmessage = null;
  try {
    const { glue, module } = event.data;
    const bindings = await import(glue);
    await bindings.default({ module_or_path: module });
  } catch (error) {
    // Rethrown outside the promise, so that the page's Worker gets an `error` event naming it.
    setTimeout(() => {
      throw new Error(`the inference worker could not start the page's module: ${error}`);
    });
  }
};
