/** Connection to the canwatch server as the UI shows it. */
import type { ConnectionInfo } from '../ws-client';

export class ConnectionStore {
  info = $state.raw<ConnectionInfo>({
    state: 'connecting',
    attempt: 0,
    retryInMs: null,
    lastError: null,
    url: '',
  });
  /** Last `{"type":"error"}` from the server (a message it did not understand). */
  serverError = $state<string | null>(null);
}
