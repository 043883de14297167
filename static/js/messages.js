// The words of the participant pages' scripts and the way numbers are written, both in the
// page's language: the server puts the translated messages in the page as a JSON block
// (data, not a script, so the site's policy allows it) and names the language in <html lang>.

const catalog = JSON.parse(document.getElementById("messages").textContent);

export const language = document.documentElement.lang;

// The message `key` with its %(name)s placeholders filled from `values`. A key or value the
// page lacks is a bug of ours, so it fails loudly instead of showing a half-made sentence.
export function t(key, values = {}) {
  const message = catalog[key];
  if (message === undefined) throw new Error(`this page has no message "${key}"`);
  return message.replace(/%\((\w+)\)s/g, (_, name) => {
    if (!(name in values)) throw new Error(`message "${key}" needs a value for ${name}`);
    return String(values[name]);
  });
}

const formats = new Map();

// `value` with exactly `digits` decimals, as the page's language writes it (2.5 -> "2,5").
export function formatNumber(value, digits = 0) {
  if (!formats.has(digits)) {
    formats.set(
      digits,
      new Intl.NumberFormat(language, { minimumFractionDigits: digits, maximumFractionDigits: digits }),
    );
  }
  // Negative zero would be written "-0".
  return formats.get(digits).format(Object.is(value, -0) ? 0 : value);
}
