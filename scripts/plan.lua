-- wrk script: POST the square plan request (path given as the first script argument).
local path = "examples/square_two_ur5.json"
function init(args)
  if #args > 0 then path = args[1] end
  local file = assert(io.open(path, "r"))
  wrk.body = file:read("*a")
  file:close()
  wrk.method = "POST"
  wrk.headers["Content-Type"] = "application/json"
end
