// Logs the page view and copies the completion code, for pasting at the recruiter's site.

import { logPageActivity } from "./api.js";
import { enableCopyCode } from "./copy-code.js";
import { showLocalDates } from "./local-dates.js";

logPageActivity("done");
showLocalDates();
enableCopyCode();
