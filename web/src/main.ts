// The application shell: who is signed in, the header (with the notification inbox) and the
// routes: sign in, projects, a project, a storyboard (its grid, panel editor and player), account.

import "./style.css";
import { api, ApiError } from "./api";
import { h, clear } from "./dom";
import type { User } from "./model";
import { signIn, signUp } from "./views/auth";
import { projectList, projectPage } from "./views/projects";
import { boardPage } from "./views/board";
import { accountPage } from "./views/account";
import { Inbox } from "./views/inbox";

export interface App {
  user: User;
  go(path: string, replace?: boolean): void;
  /** Changes the address without leaving the view (a panel opened on the board). */
  setUrl(path: string): void;
  inbox: Inbox;
  setCrumbs(...crumbs: (string | [string, string])[]): void;
}

const root = document.getElementById("app") as HTMLElement;
let disposeView: (() => void) | null = null;
let app: App | null = null;

function go(path: string, replace = false) {
  if (replace) history.replaceState(null, "", path);
  else history.pushState(null, "", path);
  void route();
}

window.addEventListener("popstate", () => void route());
document.addEventListener("click", (ev) => {
  const a = (ev.target as HTMLElement).closest("a[data-nav]") as HTMLAnchorElement | null;
  if (a && !ev.metaKey && !ev.ctrlKey && ev.button === 0) {
    ev.preventDefault();
    go(a.getAttribute("href") ?? "/");
  }
});

async function currentUser(): Promise<User | null> {
  // Without the CSRF cookie there is no session to ask about.
  if (!document.cookie.split(";").some((c) => c.trim().startsWith("ekonte_csrf="))) return null;
  try {
    return await api<User>("GET", "/auth/me");
  } catch (e) {
    if (e instanceof ApiError && e.status === 401) return null;
    throw e;
  }
}

function shell(user: User): { main: HTMLElement; crumbs: HTMLElement; inbox: Inbox } {
  clear(root);
  const crumbs = h("nav", { class: "crumbs", "aria-label": "breadcrumbs" });
  const inbox = new Inbox((path) => go(path));
  const header = h(
    "header",
    { class: "topbar" },
    h("a", { href: "/", "data-nav": true, class: "logo" }, "ekonte"),
    crumbs,
    h("div", { class: "spacer" }),
    inbox.button,
    h("a", { href: "/account", "data-nav": true, class: "account", title: "Account and mail preferences" }, user.name),
    h(
      "button",
      {
        class: "link",
        onclick: async () => {
          await api("POST", "/auth/logout").catch(() => undefined);
          app = null;
          go("/signin");
        },
      },
      "Sign out",
    ),
  );
  const main = h("main", { id: "view" });
  root.append(header, main, inbox.panel);
  return { main, crumbs, inbox };
}

let mainEl: HTMLElement | null = null;

async function route() {
  disposeView?.();
  disposeView = null;
  const path = location.pathname;
  if (path === "/signin" || path === "/signup") {
    clear(root);
    app = null;
    const view = path === "/signin" ? signIn : signUp;
    root.append(
      view((user) => {
        app = null;
        void start(user);
      }, go),
    );
    return;
  }
  if (!app) {
    const user = await currentUser().catch(() => null);
    if (!user) {
      go(`/signin`, true);
      return;
    }
    return start(user);
  }
  if (!mainEl) return;
  clear(mainEl);
  app.setCrumbs();
  let m: RegExpMatchArray | null;
  try {
    if ((m = path.match(/^\/projects\/([^/]+)$/))) disposeView = await projectPage(app, mainEl, m[1]);
    else if ((m = path.match(/^\/storyboards\/([^/]+)(?:\/panels\/([^/]+))?$/)))
      disposeView = await boardPage(app, mainEl, m[1], m[2] ?? null);
    else if (path === "/account") disposeView = await accountPage(app, mainEl);
    else disposeView = await projectList(app, mainEl);
  } catch (e) {
    mainEl.append(
      h("div", { class: "empty" }, h("h2", {}, "Not available"), h("p", {}, e instanceof Error ? e.message : String(e)), h("a", { href: "/", "data-nav": true }, "Back to your projects")),
    );
  }
}

async function start(user: User) {
  const { main, crumbs, inbox } = shell(user);
  mainEl = main;
  app = {
    user,
    go,
    setUrl: (path) => history.replaceState(null, "", path),
    inbox,
    setCrumbs(...items) {
      clear(crumbs);
      for (const c of items) {
        crumbs.append(
          h("span", { class: "sep" }, "/"),
          typeof c === "string" ? h("span", {}, c) : h("a", { href: c[1], "data-nav": true }, c[0]),
        );
      }
    },
  };
  inbox.start();
  if (location.pathname === "/signin" || location.pathname === "/signup") history.replaceState(null, "", "/");
  await route();
}

void route();
