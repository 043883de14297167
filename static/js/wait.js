// Logs the page view and shows the return window in the participant's time zone.

import { logPageActivity } from "./api.js";
import { showLocalDates } from "./local-dates.js";

logPageActivity("wait");
showLocalDates();
