// A fetch worker inlined into the notebook's single-file client (vite.widget.config.ts): an
// embedded page has no URL that a worker's file could be loaded from.
import FetchWorker from "./fetch.worker.ts?worker&inline";

export const spawnFetchWorker = () => new FetchWorker();
