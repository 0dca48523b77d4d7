/**
 * UI preferences and navigation: current tab (kept in the URL hash), theme and sound
 * (kept in localStorage), and whether the screen is phone-narrow (row heights of the
 * windowed tables depend on it, so it must be known in JS, not only in CSS).
 */
import { DEFAULT_TAB, tabFromHash, type TabId } from '../tabs';
import { initialTheme, SOUND_KEY, THEME_KEY, type Theme } from '../theme';

export const NARROW_QUERY = '(max-width: 700px)';

function storage(): Storage | null {
  try {
    return typeof localStorage === 'undefined' ? null : localStorage;
  } catch {
    return null; // private mode / disabled storage: preferences just are not kept
  }
}

export class UiStore {
  tab = $state<TabId>(DEFAULT_TAB);
  theme = $state<Theme>('dark');
  soundOn = $state(false);
  narrow = $state(false);

  private cleanups: Array<() => void> = [];

  /** Read the hash, storage and media queries, and follow their changes. */
  attach(win: Window = window): void {
    this.tab = tabFromHash(win.location.hash);
    const onHash = () => (this.tab = tabFromHash(win.location.hash));
    win.addEventListener('hashchange', onHash);
    this.cleanups.push(() => win.removeEventListener('hashchange', onHash));

    const store = storage();
    const prefersLight = win.matchMedia?.('(prefers-color-scheme: light)').matches ?? false;
    this.theme = initialTheme(store?.getItem(THEME_KEY) ?? null, prefersLight);
    // Remembered, but browsers allow audio only after a gesture: the app unlocks it on
    // the first click or key press anywhere (see App.svelte).
    this.soundOn = store?.getItem(SOUND_KEY) === 'on';
    this.applyTheme(win.document);

    const mq = win.matchMedia?.(NARROW_QUERY);
    if (mq) {
      this.narrow = mq.matches;
      const onMq = (e: MediaQueryListEvent) => (this.narrow = e.matches);
      mq.addEventListener('change', onMq);
      this.cleanups.push(() => mq.removeEventListener('change', onMq));
    }
  }

  detach(): void {
    for (const c of this.cleanups) c();
    this.cleanups = [];
  }

  setTab(tab: TabId): void {
    this.tab = tab;
    if (typeof location !== 'undefined' && tabFromHash(location.hash) !== tab) {
      history.replaceState(null, '', `#${tab}`);
    }
  }

  toggleTheme(): void {
    this.theme = this.theme === 'dark' ? 'light' : 'dark';
    storage()?.setItem(THEME_KEY, this.theme);
    if (typeof document !== 'undefined') this.applyTheme(document);
  }

  setSound(on: boolean): void {
    this.soundOn = on;
    storage()?.setItem(SOUND_KEY, on ? 'on' : 'off');
  }

  private applyTheme(doc: Document): void {
    doc.documentElement.dataset.theme = this.theme;
  }
}
