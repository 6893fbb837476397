// The account page: name, mail preference, password, API tokens; and each project's outbox.

import { all, api, describe } from "../api";
import { h, clear, toast } from "../dom";
import type { App } from "../main";
import type { MailPref, OutboxMail, Project, User } from "../model";

interface Token {
  id: string;
  name: string;
  scope: string;
  created_at: string;
  last_used_at?: string | null;
}

export async function accountPage(app: App, main: HTMLElement): Promise<() => void> {
  app.setCrumbs("Account");
  const me = await api<User>("GET", "/auth/me");
  const name = h("input", { name: "name", value: me.name, "aria-label": "Name" });
  const pref = h("select", { name: "mail_pref", "aria-label": "Mail preference" },
    ...([["each", "Each message (mentions and replies)"], ["daily", "A daily digest"], ["never", "Never"]] as [MailPref, string][]).map(([v, l]) => h("option", { value: v, selected: v === me.mail_pref }, l)));
  const profile = h("form", { class: "stack" }, h("label", {}, "Name", name), h("label", {}, "Mail me about mentions and replies", pref), h("button", { type: "submit", class: "primary" }, "Save"));
  profile.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    try {
      const u = await api<User>("PATCH", "/auth/me", { name: name.value, mail_pref: pref.value });
      app.user.name = u.name;
      app.user.mail_pref = u.mail_pref;
      toast("Saved");
    } catch (e) {
      toast(describe(e), "error");
    }
  });

  const tokens = h("ul", { class: "tokens" });
  const renderTokens = async () => {
    const items = await all<Token>("/tokens");
    clear(tokens);
    for (const t of items)
      tokens.append(h("li", {}, h("strong", {}, t.name), h("span", { class: "muted" }, ` · created ${new Date(t.created_at).toLocaleDateString()}`),
        h("button", { class: "link danger", onclick: async () => { await api("DELETE", `/tokens/${t.id}`).catch((e) => toast(describe(e), "error")); await renderTokens(); } }, "Revoke")));
  };
  const tokenForm = h("form", { class: "inline" }, h("input", { name: "name", placeholder: "Token name, e.g. render farm", required: true, "aria-label": "Token name" }),
    h("button", { type: "submit" }, "Create API token"));
  tokenForm.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    try {
      const t = await api<{ token: string }>("POST", "/tokens", { name: new FormData(tokenForm).get("name") });
      prompt("Your new token (shown once; copy it now):", t.token);
      tokenForm.reset();
      await renderTokens();
    } catch (e) {
      toast(describe(e), "error");
    }
  });

  const outbox = h("div", { class: "outbox" });
  const renderOutbox = async () => {
    const projects = (await all<Project>("/projects")).filter((p) => p.role === "owner");
    clear(outbox);
    for (const p of projects) {
      const mails = await all<OutboxMail>(`/projects/${p.id}/outbox`).catch(() => []);
      outbox.append(h("h3", {}, p.name));
      if (!mails.length) outbox.append(h("p", { class: "muted" }, "No mail."));
      else
        outbox.append(h("table", {}, h("tr", {}, h("th", {}, "To"), h("th", {}, "Subject"), h("th", {}, "State"), h("th", {}, "Attempts")),
          ...mails.map((m) => h("tr", {}, h("td", {}, m.to_email), h("td", {}, m.subject), h("td", { title: m.last_error ?? "" }, m.state), h("td", {}, m.attempts)))));
    }
  };

  main.append(h("section", { class: "page" },
    h("h1", {}, "Account"), h("p", { class: "muted" }, me.email), profile,
    h("h2", {}, "API tokens"), h("p", { class: "muted" }, "For pipelines: send as Authorization: Bearer <token>."), tokens, tokenForm,
    h("h2", {}, "Outbox of your projects"), h("p", { class: "muted" }, "Mail waits here until the server is given an SMTP server (ekonte serve --smtp smtp://host:port)."), outbox));
  await Promise.all([renderTokens(), renderOutbox()]);
  return () => undefined;
}
