// Sign in and sign up.

import { api, describe } from "../api";
import { h } from "../dom";
import type { User } from "../model";

interface SignedIn {
  user: User;
  csrf_token: string;
}

function form(
  title: string,
  fields: HTMLElement[],
  submit: string,
  action: (data: FormData) => Promise<User>,
  done: (u: User) => void,
  footer: HTMLElement,
): HTMLElement {
  const error = h("p", { class: "error", role: "alert" });
  const button = h("button", { type: "submit", class: "primary" }, submit);
  const f = h("form", { class: "auth-card" }, h("h1", {}, "ekonte"), h("h2", {}, title), ...fields, error, button, footer);
  f.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    error.textContent = "";
    button.disabled = true;
    try {
      done(await action(new FormData(f)));
    } catch (e) {
      error.textContent = describe(e);
    } finally {
      button.disabled = false;
    }
  });
  return h("div", { class: "auth" }, f);
}

const field = (label: string, name: string, type: string, extra: Record<string, string | boolean> = {}) =>
  h("label", {}, label, h("input", { name, type, required: true, ...extra }));

export function signIn(done: (u: User) => void, go: (p: string) => void): HTMLElement {
  return form(
    "Sign in",
    [field("E-mail", "email", "email", { autocomplete: "email" }), field("Password", "password", "password", { autocomplete: "current-password" })],
    "Sign in",
    async (d) => (await api<SignedIn>("POST", "/auth/login", { email: d.get("email"), password: d.get("password") })).user,
    done,
    h("p", {}, "New here? ", h("a", { href: "/signup", onclick: (e: Event) => (e.preventDefault(), go("/signup")) }, "Create an account")),
  );
}

export function signUp(done: (u: User) => void, go: (p: string) => void): HTMLElement {
  return form(
    "Create your account",
    [
      field("Name", "name", "text", { autocomplete: "name" }),
      field("E-mail", "email", "email", { autocomplete: "email" }),
      field("Password (at least 8 characters)", "password", "password", { minlength: "8", autocomplete: "new-password" }),
    ],
    "Sign up",
    async (d) =>
      (await api<SignedIn>("POST", "/auth/register", { name: d.get("name"), email: d.get("email"), password: d.get("password") })).user,
    done,
    h("p", {}, "Have an account? ", h("a", { href: "/signin", onclick: (e: Event) => (e.preventDefault(), go("/signin")) }, "Sign in")),
  );
}
