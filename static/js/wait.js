// Logs the page view, shows the return window in the participant's time zone and copies
// the code of the session just finished, where the recruiter gives one.

import { logPageActivity } from "./api.js";
import { enableCopyCode } from "./copy-code.js";
import { showLocalDates } from "./local-dates.js";

logPageActivity("wait");
showLocalDates();
enableCopyCode();
